# Writes each finished run's result.csv (the layout `hetnet reproduce` writes) from `hetnet eval`
# on both start sets with the run's own seed, so `hetnet reproduce --table-only` can tabulate
# runs that were trained by `hetnet train` (seconds: the training time, summed from timing.csv).
import csv, json, os, subprocess, sys
# usage: python3 results_csv.py REPRO_DIR [HETNET_BINARY]
R = sys.argv[1]
hetnet = sys.argv[2] if len(sys.argv) > 2 else 'build/hetnet'
for method in sorted(os.listdir(os.path.join(R, 'pp'))):
    for sd in sorted(os.listdir(os.path.join(R, 'pp', method))):
        d = os.path.join(R, 'pp', method, sd)
        if os.path.exists(os.path.join(d, 'result.csv')) or not os.path.exists(os.path.join(d, 'eval.json')):
            continue
        seed = int(json.load(open(os.path.join(d, 'config.json')))['seed'])
        assert 'seed%d' % seed == sd, (d, seed)
        secs = sum(float(r['seconds']) for r in csv.DictReader(open(os.path.join(d, 'timing.csv'))))
        lines = ['env,method,seed,starts,episodes,avg_steps,se_steps,success_rate,avg_reward,se_reward,seconds']
        for starts in ('ours', 'published'):
            out = subprocess.run([hetnet, 'eval', '--checkpoint', os.path.join(d, 'checkpoint.safetensors'),
                                  '--starts', starts, '--seed', str(seed), '--json'], check=True,
                                 capture_output=True, text=True).stdout
            e = json.loads(out)
            lines.append(','.join(str(x) for x in ['pp', method, seed, starts, e['episodes'], e['avg_steps'], e['se_steps'],
                                                   e['success_rate'], e['avg_reward'], e['se_reward'], round(secs, 1)]))
        ours = json.load(open(os.path.join(d, 'eval.json')))['avg_steps']
        assert abs(float(lines[1].split(',')[5]) - ours) < 1e-9, (d, lines[1], ours)  # the same evaluation as training's end
        open(os.path.join(d, 'result.csv'), 'w').write('\n'.join(lines) + '\n')
        print(d, lines[1].split(',')[5], lines[2].split(',')[5])
