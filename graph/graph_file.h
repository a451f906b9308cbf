// graph/graph_file.h — a HeteroGraph to and from a text file.
//
// One readable format, easy to write from any language:
//
//   hetnet-graph 1
//   node paper 3                  a node type and its node count
//   node author 2
//   edge author writes paper 2    an edge type (source, relation, destination) and its edge count,
//   0 1                           then one "source destination" line per edge, in the given order
//   1 2
//
// Blank lines and lines starting with '#' are allowed anywhere. Node and edge
// types get their ids in the order they appear; an edge type names node types
// declared above it; every edge type of the schema is written, empty ones too.
// Loading validates every line and refuses a fault with one message naming
// the file, the line and what was expected (std::runtime_error), never a
// crash: a wrong header, an unknown keyword or node type, a type declared
// twice, a count or id that is not a whole number or is out of range, edge
// lines fewer or more than the header said. save_graph ends the file with
// "checksum fnv1a64 HEX" over every byte before that line; load_graph verifies
// it when present (an edited or damaged file is refused, naming both sums) and
// reads a file without one (written by hand) as it is. Saving is atomic
// (io/file.h): a failed save leaves the old file in place.
#pragma once

#include "graph/hetero_graph.h"

#include <string>

namespace hn::graph {

void save_graph(const std::string& path, const HeteroGraph& g);
// A graph on a new schema built from the file's declarations.
HeteroGraph load_graph(const std::string& path);

}  // namespace hn::graph
