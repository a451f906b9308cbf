#!/usr/bin/env python3
"""Seeded adversarial runs of `hetnet`: odd option values, odd paths, odd files, kills, full disks, races.

Each case runs one `hetnet` command (a tiny training run, a resume, eval, render or eval-set)
with one thing wrong or unusual: an integer or float option given a value of the wrong form
or range, a text option given an empty, huge, binary or path-like value, an output or input
that is a FIFO, a device, a directory, a link loop or a name too long, a config or start file
of random lines. A case passes when the command succeeds, or exits non-zero with exactly one
line on stderr, at most 2100 characters long, with no raw control characters; it fails when it
hangs (30 s), dies of a signal, prints several lines or none, or exits 0 on a value that must be
refused.

Three kinds of case check the run directory's files against an uninterrupted run of the same
seed (log.csv byte for byte, timing.csv and eval_curve.csv row for row, the checkpoint loading):
  kill        SIGKILL at a random moment of a 40-epoch run, then --resume to the end;
  full-disk   the run on a small tmpfs with a random few KiB free (root only; skipped where
              mounting is not allowed), then the space freed and the run resumed;
  concurrent  two trainings into one folder at once, or a training beside an eval writing into
              its folder: one of them refused in one line, the other's files whole;
  mpi         `mpirun -np 2` training with one rank (or the launcher) killed or stopped at a random
              moment: the job ends within 30 s, its files are whole, and a resume in one
              process matches an uninterrupted two-slice run (skipped without mpirun).
Prints the failures and a count; exits 1 if any.

    scripts/adversarial_cli.py --hetnet build/hetnet --seed 1 --cases 500
"""
import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time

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


# the kinds of case, train three times as often as each other
KINDS = ['train', 'train', 'train', 'resume', 'eval', 'render', 'eval-set', 'file', 'kill', 'full-disk', 'concurrent',
         'mpi']
LONG = ['--epochs', '40', '--checkpoint-every', '3', '--threads', '1']  # the kill / full-disk / race runs


def rows(path):
    """The lines of a CSV file, or None when it is missing."""
    try:
        with open(path, encoding='utf-8', errors='replace') as f:
            return f.read().splitlines()
    except OSError:
        return None


def compare_run(d, ref, skip=frozenset()):
    """What is wrong with run folder d against the uninterrupted run ref ('' when nothing)."""
    if 'log.csv' not in skip and rows(os.path.join(d, 'log.csv')) != rows(os.path.join(ref, 'log.csv')):
        return 'log.csv differs from the uninterrupted run\'s'
    for name in ('timing.csv', 'eval_curve.csv'):
        got, want = rows(os.path.join(d, name)), rows(os.path.join(ref, name))
        if got is None or want is None or len(got) != len(want) or got[0] != want[0]:
            return f'{name} has {None if got is None else len(got)} lines, the uninterrupted run {len(want)}'
        if [r.split(',')[0] for r in got] != [r.split(',')[0] for r in want]:
            return f'{name}\'s epochs differ from the uninterrupted run\'s'
    with open(os.path.join(d, 'checkpoint.safetensors'), 'rb') as a, open(os.path.join(ref, 'checkpoint.safetensors'), 'rb') as b:
        if a.read() != b.read():
            return 'the checkpoint differs from the uninterrupted run\'s'
    return ''


def partial_files_whole(hetnet, d):
    """What is wrong with an unfinished run folder's files ('' when nothing): every CSV starts
    with its header, and a checkpoint, when there is one, loads."""
    for name, head in (('log.csv', 'epoch,env_steps'), ('timing.csv', 'epoch,seconds'), ('eval_curve.csv', 'epoch,env_steps')):
        r = rows(os.path.join(d, name))
        if r is not None and r and not r[0].startswith(head):
            return f'{name} lost its header: {r[0][:60]!r}'
        if r is not None and any(len(x.split(',')) != len(r[0].split(',')) for x in r[1:]):
            return f'{name} has a cut row'
    ck = os.path.join(d, 'checkpoint.safetensors')
    if os.path.exists(ck):
        p = subprocess.run([hetnet, 'eval', '--checkpoint', ck, '--episodes', '1'], capture_output=True, timeout=30)
        if p.returncode != 0:
            return 'the checkpoint left in place does not load: ' + p.stderr.decode('utf-8', 'replace')[:200]
    return ''


def one_line(err):
    """An error of a run that had started: one line after the run's own announcements."""
    lines = [l for l in err.splitlines() if l.strip() and not (l.startswith('training ') and ' -> ' in l)
             and 'has no checkpoint yet: starting the run over' not in l]
    return len(lines) == 1 and len(lines[0]) <= 2100


def run_kill(hetnet, rng, d, ref, budget):
    """SIGKILL a run at a random moment, resume it, and compare with the uninterrupted run."""
    p = subprocess.Popen([hetnet, 'train', *TINY[:-2], *LONG, '--out', d], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
    time.sleep(rng.uniform(0, budget))
    p.send_signal(signal.SIGKILL)
    p.communicate()
    if p.returncode == 0:
        return compare_run(d, ref)  # finished first
    wrong = partial_files_whole(hetnet, d)
    if wrong:
        return 'after the kill: ' + wrong
    r = subprocess.run([hetnet, 'train', '--resume', d, '--quiet'], capture_output=True, timeout=60, stdin=subprocess.DEVNULL)
    if r.returncode != 0:
        if not os.path.exists(os.path.join(d, 'checkpoint.safetensors')) and one_line(r.stderr.decode('utf-8', 'replace')):
            return ''  # killed before the first checkpoint: nothing to resume, said in one line
        return 'the resume after a kill failed: ' + r.stderr.decode('utf-8', 'replace')[:300]
    return compare_run(d, ref)


def run_full_disk(hetnet, rng, mnt, ref):
    """A run on a tmpfs with a few KiB free; then the space freed and the run resumed."""
    d = os.path.join(mnt, 'run')
    filler = os.path.join(mnt, 'filler')
    st = os.statvfs(mnt)
    free = st.f_bavail * st.f_frsize
    keep = rng.randint(0, 48) * 1024
    with open(filler, 'wb') as f:
        try:
            f.write(b'\0' * max(0, free - keep))
        except OSError:
            pass
    try:
        p = subprocess.run([hetnet, 'train', *TINY[:-2], *LONG, '--out', d], capture_output=True, timeout=60,
                           stdin=subprocess.DEVNULL)
        err = p.stderr.decode('utf-8', 'replace')
        if p.returncode != 0 and not one_line(err):
            return f'on a full disk: not one line on stderr: {err[:300]}'
        if p.returncode < 0:
            return f'on a full disk: died of signal {-p.returncode}'
        if p.returncode == 0:
            return compare_run(d, ref)
        wrong = partial_files_whole(hetnet, d)
        if wrong:
            return 'on a full disk: ' + wrong
    finally:
        os.remove(filler)
    if not os.path.exists(os.path.join(d, 'checkpoint.safetensors')):
        return ''
    r = subprocess.run([hetnet, 'train', '--resume', d, '--quiet'], capture_output=True, timeout=60, stdin=subprocess.DEVNULL)
    if r.returncode != 0:
        return 'the resume after a full disk failed: ' + r.stderr.decode('utf-8', 'replace')[:300]
    return compare_run(d, ref)


def run_concurrent(hetnet, rng, d, ref):
    """Two writers into one run folder at once: one is refused in one line, the other's files whole."""
    first = [hetnet, 'train', *TINY[:-2], *LONG, '--out', d]
    second = rng.choice([first, [hetnet, 'eval', '--env', 'pp', '--policy', 'random', '--episodes', '2',
                                 '--json-out', os.path.join(d, rng.choice(['config.json', 'eval.json', 'x.json']))],
                         [hetnet, 'eval-set', '--env', 'pp', '--episodes', '2', '--out', os.path.join(d, 'log.csv')]])
    a = subprocess.Popen(first, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
    time.sleep(rng.uniform(0, 0.05))
    b = subprocess.run(second, capture_output=True, timeout=60, stdin=subprocess.DEVNULL)
    _, a_err = a.communicate(timeout=60)
    for p, err in ((a, a_err), (b, b.stderr)):
        if p.returncode < 0:
            return f'died of signal {-p.returncode}'
        if p.returncode != 0 and not one_line(err.decode('utf-8', 'replace')):
            return 'a refused writer printed: ' + err.decode('utf-8', 'replace')[:300]
    if second is first:  # two trainings: exactly one runs, into a folder like an uninterrupted run's
        if a.returncode == 0 and b.returncode == 0:
            return 'two trainings into one folder both succeeded'
        if a.returncode != 0 and b.returncode != 0:
            return 'neither training succeeded: ' + a_err.decode('utf-8', 'replace')[:200]
        return compare_run(d, ref)
    # a training and an eval writing into its folder: the eval is refused while the training holds
    # the folder, the training refused when the eval's file is there first; an eval after the
    # training's end replaces its one file, and the rest must be the uninterrupted run's
    if a.returncode != 0 and b.returncode != 0:
        return 'both writers were refused: ' + a_err.decode('utf-8', 'replace')[:200]
    if a.returncode != 0:
        return ''
    return compare_run(d, ref, skip={'log.csv'} if second[1] == 'eval-set' and b.returncode == 0 else set())


def rank_pids(d):
    """The pids of the processes training into d, by MPI rank (-1: not a rank)."""
    found = {}
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as f:
                args = f.read().split(b'\0')
            if d.encode() not in args or not any(a.endswith(b'hetnet') for a in args):
                continue
            with open(f'/proc/{pid}/environ', 'rb') as f:
                env = dict(x.split(b'=', 1) for x in f.read().split(b'\0') if b'=' in x)
            found[int(env.get(b'OMPI_COMM_WORLD_RANK', b'-1'))] = int(pid)
        except (OSError, ValueError):
            pass
    return found


def run_mpi(hetnet, rng, d, ref2):
    """A 2-rank job with a rank or the launcher killed or stopped at a random moment."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT='1', OMPI_ALLOW_RUN_AS_ROOT_CONFIRM='1',
               OMPI_MCA_rmaps_base_oversubscribe='1')
    d = os.path.abspath(d)
    job = subprocess.Popen(['mpirun', '-q', '-np', '2', hetnet, 'train', *TINY[:-2], *LONG, '--mpi-timeout', '2',
                            '--out', d], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                           env=env, start_new_session=True)
    time.sleep(rng.uniform(0.3, 1.5))
    victim = rng.choice([0, 1, 'launcher'])
    # a stopped launcher is a job paused on purpose (Ctrl-Z), not a fault: only ranks are stopped
    sig = rng.choice([signal.SIGKILL, signal.SIGTERM] + ([signal.SIGSTOP] if victim != 'launcher' else []))
    pid = job.pid if victim == 'launcher' else rank_pids(d).get(victim)
    if pid:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pid = None
    try:
        _, err = job.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(job.pid, signal.SIGKILL)
        job.communicate()
        for p in rank_pids(d).values():
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if sig == signal.SIGSTOP and not compare_run(d, ref2):
            return ''  # stopped after the work was done (in its exit): the launcher waits for it, as any parent would
        return f'{signal.Signals(sig).name} to {victim}: the job did not end within 30 s'
    finally:
        for p in rank_pids(d).values():  # a stopped rank the launcher left behind
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
    time.sleep(0.2)
    if job.returncode == 0:
        return compare_run(d, ref2) if pid is None or sig != signal.SIGKILL else (
            '' if not compare_run(d, ref2) else f'{victim} killed, yet the job exited 0: ' + compare_run(d, ref2))
    wrong = partial_files_whole(hetnet, d)
    if wrong:
        return f'{signal.Signals(sig).name} to {victim}: ' + wrong
    r = subprocess.run([hetnet, 'train', '--resume', d, '--quiet'], capture_output=True, timeout=60, stdin=subprocess.DEVNULL)
    if r.returncode != 0:
        if not os.path.exists(os.path.join(d, 'config.json')) and one_line(r.stderr.decode('utf-8', 'replace')):
            return ''  # stopped before the run folder was written: nothing to resume, said in one line
        return f'{signal.Signals(sig).name} to {victim}: the resume failed: ' + r.stderr.decode('utf-8', 'replace')[:300]
    return compare_run(d, ref2)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--hetnet', default='build/hetnet')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--cases', type=int, default=200)
    ap.add_argument('--kinds', default=','.join(KINDS), help='the kinds of case to draw from (default: all): ' +
                    ', '.join(dict.fromkeys(KINDS)))
    args = ap.parse_args()
    kinds = [k for k in KINDS if k in args.kinds.split(',')]
    unknown = set(args.kinds.split(',')) - set(KINDS)
    if unknown or not kinds:
        sys.exit(f'--kinds: unknown {sorted(unknown)} (allowed: {", ".join(dict.fromkeys(KINDS))})')
    hetnet = os.path.abspath(args.hetnet)
    rng = random.Random(args.seed)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a kill still unmounts and removes the scratch folder
    work = tempfile.mkdtemp(prefix='hetnet-adversarial-')
    try:
        os.chdir(work)
        os.mkfifo('fifo')
        os.symlink('loop2', 'loop1')
        os.symlink('loop1', 'loop2')
        base = os.path.join(work, 'base')
        if subprocess.run([hetnet, 'train', *TINY, '--out', base], capture_output=True).returncode != 0:
            sys.exit('the base run failed')
        ref = os.path.join(work, 'ref')  # the uninterrupted run the kill, full-disk and race cases must match
        t0 = time.monotonic()
        if subprocess.run([hetnet, 'train', *TINY[:-2], *LONG, '--out', ref], capture_output=True).returncode != 0:
            sys.exit('the reference run failed')
        budget = 1.2 * (time.monotonic() - t0)
        ref2 = os.path.join(work, 'ref2')  # the same on two slices: what a 2-rank job must match
        two = [a if a != '1' or LONG[i - 1] != '--threads' else '2' for i, a in enumerate(LONG)]
        if subprocess.run([hetnet, 'train', *TINY[:-2], *two, '--out', ref2], capture_output=True).returncode != 0:
            sys.exit('the two-thread reference run failed')
        has_mpi = shutil.which('mpirun') is not None
        if not has_mpi:
            print('mpi cases skipped: no mpirun')
        mnt = os.path.join(work, 'small-disk')
        os.mkdir(mnt)
        can_fill = os.geteuid() == 0 and subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=512k', 'tmpfs', mnt],
                                                        capture_output=True).returncode == 0
        if not can_fill:
            print('full-disk cases skipped: cannot mount a small tmpfs here (needs root)')
        texts = ['', 'x\ty', 'a' * 5000, 'fifo', '.', '/dev/null', 'nonexist/deep/x', '\x1b[31mred', 'loop1/x',
                 'n' * 300, base, base + '/log.csv', base + '/log.csv/x']
        failures, refused, succeeded, drawn = [], 0, 0, {}
        for i in range(args.cases):
            kind = rng.choice(kinds)
            drawn[kind] = drawn.get(kind, 0) + 1
            value = None
            if kind in ('kill', 'full-disk', 'concurrent', 'mpi'):
                if (kind == 'full-disk' and not can_fill) or (kind == 'mpi' and not has_mpi):
                    kind = 'kill'
                d = f'run{i}'
                try:
                    why = (run_kill(hetnet, rng, d, ref, budget) if kind == 'kill' else
                           run_full_disk(hetnet, rng, mnt, ref) if kind == 'full-disk' else
                           run_mpi(hetnet, rng, d, ref2) if kind == 'mpi' else
                           run_concurrent(hetnet, rng, d, ref))
                except subprocess.TimeoutExpired:
                    why = 'hung (60 s)'
                finally:
                    shutil.rmtree(os.path.join(mnt, 'run'), ignore_errors=True)
                if why:
                    failures.append(f'{kind}: {why}')
                else:
                    succeeded += 1
                continue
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
        print('cases by kind: ' + ', '.join(f'{k} {drawn[k]}' for k in dict.fromkeys(KINDS) if k in drawn))
        print(f'{args.cases} cases (seed {args.seed}): {succeeded} succeeded, {refused} refused in one line, '
              f'{len(failures)} failed')
        return 1 if failures else 0
    finally:
        os.chdir('/')
        subprocess.run(['umount', os.path.join(work, 'small-disk')], capture_output=True)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
