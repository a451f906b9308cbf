#!/usr/bin/env python3
"""Seeded adversarial runs of `hetnet`: odd option values, odd paths, odd files.

Each case runs one `hetnet` command (a tiny training run, a resume, eval, render or eval-set)
with one thing wrong or unusual: an integer or float option given a value of the wrong form
or range, a text option given an empty, huge, binary or path-like value, an output or input
that is a FIFO, a device, a directory, a link loop or a name too long, a config or start file
of random lines. A case passes when the command succeeds, or exits non-zero with exactly one
line on stderr, at most 2100 characters long, with no raw control characters; it fails when it
hangs (30 s), dies of a signal, prints several lines or none, or exits 0 on a value that must be
refused. Prints the failures and a count; exits 1 if any.

    scripts/adversarial_cli.py --hetnet build/hetnet --seed 1 --cases 500
"""
import argparse
import os
import random
import shutil
import subprocess
import sys
import tempfile

TINY = ['--env', 'pp', '--dim', '3', '--predators', '1', '--max-steps', '6', '--hidden', '4', '--heads', '2',
        '--head-dim', '2', '--batch', '2', '--updates', '1', '--eval-episodes', '3', '--quiet', '--epochs', '1']
INTS = ['-1', '0', '1', '2', '0x10', '9999999999', '', ' 5', '5 ', 'nan', '3.5', '+3', '007', '1e3',
        '2147483648', '-2147483649', '5x', '\u0663']
FLOATS = ['nan', 'inf', '-inf', '1e400', '-0', '0', '1e-400', '0x1p3', '.5', '5.', '1,5', '', '1e-9', '  2',
          '1e309', '-1e-320']
INT_OPTS = ['--dim', '--vision', '--predators', '--capture', '--max-steps', '--capture-vision', '--fires',
            '--epochs', '--updates', '--batch', '--segment', '--detach-every', '--ppo-epochs',
            '--checkpoint-every', '--layers', '--hidden', '--heads', '--head-dim', '--message-bits', '--threads',
            '--eval-episodes', '--seed']
FLOAT_OPTS = ['--lr', '--gamma', '--lambda', '--policy-coef', '--value-coef', '--entropy-coef', '--grad-clip',
              '--ppo-clip', '--reward-scale', '--gumbel-tau', '--comm-range', '--mpi-timeout']
TEXT_OPTS = ['--env', '--reward', '--model', '--critic', '--rollout', '--optimizer', '--binarize', '--starts',
             '--config', '--out']
# values no option may accept (but --seed, an unsigned 64-bit integer, takes any digits): a run
# given one of them must not succeed
NEVER = {'0x10', '9999999999', ' 5', '5 ', 'nan', '3.5', '1e3', '5x', '\u0663', '', '1,5', '0x1p3', '1e400',
         '1e309', '  2'}


def random_lines(rng, n):
    pieces = ['lr = 0.01', 'epochs = 2', '# comment', 'x', ' = 3', 'lr =', 'out = "a#b"', '\x00', 'batch = 1e9',
              'env = fc', 'episode,prey_x', '0,1,2,3', '-1,0,0', '1,2', 'nan,nan', '9' * 40, '\ufeffa = b']
    return '\n'.join(rng.choice(pieces) for _ in range(n)) + rng.choice(['', '\n'])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--hetnet', default='build/hetnet')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--cases', type=int, default=200)
    args = ap.parse_args()
    hetnet = os.path.abspath(args.hetnet)
    rng = random.Random(args.seed)
    work = tempfile.mkdtemp(prefix='hetnet-adversarial-')
    try:
        os.chdir(work)
        os.mkfifo('fifo')
        os.symlink('loop2', 'loop1')
        os.symlink('loop1', 'loop2')
        base = os.path.join(work, 'base')
        if subprocess.run([hetnet, 'train', *TINY, '--out', base], capture_output=True).returncode != 0:
            sys.exit('the base run failed')
        texts = ['', 'x\ty', 'a' * 5000, 'fifo', '.', '/dev/null', 'nonexist/deep/x', '\x1b[31mred', 'loop1/x',
                 'n' * 300, base, base + '/log.csv', base + '/log.csv/x']
        failures, refused, succeeded = [], 0, 0
        for i in range(args.cases):
            kind = rng.choice(['train', 'train', 'train', 'resume', 'eval', 'render', 'eval-set', 'file'])
            value = None
            if kind == 'train':
                cmd = [hetnet, 'train', *TINY, '--out', f'run{i}']
                family = rng.choice(['int', 'float', 'text'])
                opt = rng.choice({'int': INT_OPTS, 'float': FLOAT_OPTS, 'text': TEXT_OPTS}[family])
                value = rng.choice({'int': INTS, 'float': FLOATS, 'text': texts}[family])
                if opt == '--out':
                    cmd = cmd[:-2]
                cmd += [opt, value]
            elif kind == 'resume':
                d = f'res{i}'
                shutil.copytree(base, d)
                opt = rng.choice(INT_OPTS + FLOAT_OPTS)
                value = rng.choice(INTS if opt in INT_OPTS else FLOATS)
                cmd = [hetnet, 'train', '--resume', d, '--epochs', '2', '--quiet', opt, value]
            elif kind == 'file':  # a config or start file of random lines
                name = f'f{i}.txt'
                with open(name, 'w', encoding='utf-8', errors='surrogateescape') as f:
                    f.write(random_lines(rng, rng.randint(0, 6)))
                if rng.random() < 0.5:
                    cmd = [hetnet, 'train', '--config', name, *TINY, '--out', f'run{i}']
                else:
                    cmd = [hetnet, 'eval', '--env', 'pp', '--episodes', '2', '--starts', name]
            else:
                cmd = [hetnet, kind]
                if kind in ('eval', 'render'):
                    cmd += ['--checkpoint', rng.choice([base + '/checkpoint.safetensors', base, 'fifo', '/dev/null',
                                                        base + '/log.csv'])]
                opt = rng.choice(['--episodes', '--threads', '--seed', '--episode', '--starts', '--env', '--out',
                                  '--json-out', '--policy'])
                value = rng.choice(INTS + texts)
                cmd += [opt, value]
            try:
                p = subprocess.run(cmd, capture_output=True, timeout=30, stdin=subprocess.DEVNULL)
                rc, err = p.returncode, p.stderr.decode('utf-8', 'replace')
            except subprocess.TimeoutExpired:
                rc, err = None, ''
            lines = [l for l in err.splitlines() if l.strip()]
            shown = ' '.join(repr(a) if (' ' in a or a == '' or len(a) > 40 or not a.isprintable()) else a
                             for a in cmd[1:])[:300]
            why = ''
            if rc is None:
                why = 'hung (30 s)'
            elif rc < 0:
                why = f'died of signal {-rc}'
            elif rc != 0 and len(lines) != 1:
                why = f'{len(lines)} lines on stderr'
            elif rc != 0 and len(lines[0]) > 2100:
                why = f'a {len(lines[0])}-character message'
            elif rc != 0 and any(ord(c) < 32 and c != '\t' for c in lines[0]):
                why = 'raw control characters in the message'
            elif rc == 0 and kind in ('train', 'resume') and value in NEVER and not (opt == '--seed' and value.isdigit()):
                why = f'accepted {value!r}'
            if why:
                failures.append(f'{why}: hetnet {shown} | {" / ".join(l[:200] for l in lines[:3])}')
            elif rc == 0:
                succeeded += 1
            else:
                refused += 1
        for f in failures:
            print('FAIL', f)
        print(f'{args.cases} cases (seed {args.seed}): {succeeded} succeeded, {refused} refused in one line, '
              f'{len(failures)} failed')
        return 1 if failures else 0
    finally:
        os.chdir('/')
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
