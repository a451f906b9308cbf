#!/usr/bin/python3
"""Writes each finished run's result.csv (the layout `hetnet reproduce` writes) from `hetnet eval`
on both start sets with the run's own seed, so that `hetnet reproduce --table-only` can tabulate
runs trained by `hetnet train` and copied into a reproduction's folder as ENV/METHOD/seedS/
(seconds: the training time, summed from the run's timing.csv). Runs that already have a
result.csv, or have no eval.json yet (unfinished), are skipped.

Usage: scripts/results_csv.py REPRO_DIR [HETNET_BINARY]   (default binary: build/hetnet)
"""
import csv
import json
import os
import subprocess
import sys

if len(sys.argv) < 2 or sys.argv[1] in ('-h', '--help'):
    sys.exit(__doc__)
root = sys.argv[1]
hetnet = sys.argv[2] if len(sys.argv) > 2 else 'build/hetnet'
for env in sorted(e for e in os.listdir(root) if e in ('pp', 'pcp')):
    for method in sorted(os.listdir(os.path.join(root, env))):
        for sd in sorted(os.listdir(os.path.join(root, env, method))):
            d = os.path.join(root, env, method, sd)
            if os.path.exists(os.path.join(d, 'result.csv')) or not os.path.exists(os.path.join(d, 'eval.json')):
                continue
            seed = int(json.load(open(os.path.join(d, 'config.json')))['seed'])
            if 'seed%d' % seed != sd:
                sys.exit(f'{d}: its config.json says seed {seed}, its folder {sd}')
            secs = sum(float(r['seconds']) for r in csv.DictReader(open(os.path.join(d, 'timing.csv'))))
            lines = ['env,method,seed,starts,episodes,avg_steps,se_steps,success_rate,avg_reward,se_reward,seconds']
            for starts in ('ours', 'published'):
                out = subprocess.run([hetnet, 'eval', '--checkpoint', os.path.join(d, 'checkpoint.safetensors'),
                                      '--starts', starts, '--seed', str(seed), '--json'], check=True,
                                     capture_output=True, text=True).stdout
                e = json.loads(out)
                lines.append(','.join(str(x) for x in [env, method, seed, starts, e['episodes'], e['avg_steps'],
                                                       e['se_steps'], e['success_rate'], e['avg_reward'],
                                                       e['se_reward'], round(secs, 1)]))
            ours = json.load(open(os.path.join(d, 'eval.json')))['avg_steps']
            if abs(float(lines[1].split(',')[5]) - ours) > 1e-9:  # the same evaluation as the training's end
                sys.exit(f'{d}: eval on our starts gave {lines[1].split(",")[5]}, the run\'s eval.json {ours}')
            tmp = os.path.join(d, 'result.csv.tmp')
            open(tmp, 'w').write('\n'.join(lines) + '\n')
            os.replace(tmp, os.path.join(d, 'result.csv'))
            print(d, lines[1].split(',')[5], lines[2].split(',')[5])
