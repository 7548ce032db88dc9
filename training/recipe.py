"""The whole recipe in one command: dataset -> step 1 -> step 2 -> baseline -> export (float
and int8 of the model and of the baseline) -> evaluation.

  /usr/bin/python3 -m training.recipe --config tiny --out runs/tiny
  /usr/bin/python3 -m training.recipe --config default --out runs/default --data DATASET
  /usr/bin/python3 -m training.recipe --config default --out runs/default --nproc 2

Without --data the dataset is generated first with the C++ generator (issue 3):
  build/bin/meshtalk-lab dataset --out RUN/dataset --train-identities N --val-identities N
      --test-identities N --sentences-per-identity M --seed S --engines E [--bank-voices]
With --step2-people N (default per config, STEP2_PEOPLE) N more people for step 2 alone:
  build/bin/meshtalk-lab dataset --out RUN/dataset_step2 --train-identities N --val-identities 0
      --test-identities 0 --sentences-per-identity M --seed S+1 --engines E [--bank-voices]
with M, S, E and the voices the dataset's own (read from its dataset.json; E: --engines, by
default ENGINES of the config): other people, drawn
from another seed; the generator keeps the train split's sentences and voices apart from the
test split's whatever the seed. With them, --step1-more-iters N (default per config,
STEP1_MORE_ITERS) fine-tunes the finished step 1 (then in RUN/step1_first/) on both datasets
for N iterations into RUN/step1.ckpt, which step 2 builds on; the baseline trains on both.
Every stage resumes from its checkpoint, so rerunning the command after an interruption
continues where it stopped; SIGTERM or SIGHUP ends the running stage too. Timings go to
RUN/recipe.json (seconds per stage, summed over the runs that resumed it), metrics to
RUN/eval.json (--eval-sequences N: only the test split's first N sequences; the Python
evaluation of the default model takes about 6 s per sequence on this project's machine, the
whole 1,200-sequence test split about 2 hours; `build/bin/meshtalk-lab eval` does it in 13 minutes
with the int8 files).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from .config import apply_overrides, get_config
from .facemodel import REPO_ROOT

# Dataset sizes per config (identities train/val/test, sentences per identity).
DATASET_SIZES = {"tiny": (6, 2, 2, 6), "default": (150, 20, 40, 30)}
# More training people for step 2 alone, per config (--step2-people): the context model
# overfits the step-1 training set, and the frozen step-1 encoder labels new people for free.
STEP2_PEOPLE = {"tiny": 0, "default": 300}
# Iterations of step 1 fine-tuned on those people too (--step1-more-iters): more voices for the
# audio encoder, from the finished step 1 (a cheaper way there than step 1 from scratch on all).
STEP1_MORE_ITERS = {"tiny": 0, "default": 3000}
# The speech engines whose voices the people take (meshtalk-lab dataset --engines), per config:
# the tiny models of the tests stay with espeak-ng, the fastest and always installed.
ENGINES = {"tiny": "espeak-ng", "default": "espeak-ng,flite,festival"}


def dataset_command(exe, out, sizes, seed: int, bank_voices: bool, engines: str):
    """The generator's command line for identities train/val/test and sentences `sizes`."""
    cmd = [str(exe), "dataset", "--out", str(out), "--train-identities", str(sizes[0]),
           "--val-identities", str(sizes[1]), "--test-identities", str(sizes[2]),
           "--sentences-per-identity", str(sizes[3]), "--seed", str(seed), "--engines", engines]
    return cmd + (["--bank-voices"] if bank_voices else [])


def rank_args(cfg, nproc: int):
    """The training stages' extra arguments for `nproc` data-parallel ranks: each rank takes
    train.batch / nproc segments, so that a step still averages train.batch of them and the
    run trains as it would in one process (training.train's own --nproc keeps train.batch
    per rank)."""
    if nproc < 1:
        raise ValueError(f"--nproc {nproc}: must be at least 1")
    if nproc == 1:
        return []
    if cfg.train.batch % nproc:
        raise ValueError(f"--nproc {nproc} does not divide train.batch={cfg.train.batch}: "
                         f"each rank takes an equal share of the batch")
    return ["--nproc", str(nproc), "--set", f"train.batch={cfg.train.batch // nproc}"]


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m training.recipe", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="default")
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--out", required=True)
    p.add_argument("--data", default=None, help="use this dataset, skip generation")
    p.add_argument("--meshtalk", default=str(REPO_ROOT / "build" / "bin" / "meshtalk-lab"),
                   help="the lab tool that generates datasets (meshtalk-lab)")
    p.add_argument("--identities", default=None, metavar="TRAIN,VAL,TEST,SENTENCES")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--bank-voices", action="store_true",
                   help="generate the dataset with `meshtalk-lab dataset --bank-voices` (training "
                        "people in the bank's 16 voices, as for the first shipped model)")
    p.add_argument("--engines", default=None, metavar="LIST",
                   help="speech engines of the generated datasets (meshtalk-lab dataset --engines; "
                        "default: espeak-ng,flite,festival, the tiny config espeak-ng)")
    p.add_argument("--facekit", default=None)
    p.add_argument("--device", default=None, choices=["cpu", "cuda"])
    p.add_argument("--no-baseline", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--sequential", action="store_true",
                   help="train the baseline after step 2, not beside steps 1 and 2")
    p.add_argument("--nproc", type=int, default=1, metavar="N",
                   help="train steps 1, 2 and the baseline one after the other, each in N "
                        "data-parallel ranks with train.batch/N segments per rank (on this "
                        "project's 2-core machine --nproc 2 trains step 1 in 0.7 s per "
                        "iteration instead of 1.2)")
    p.add_argument("--step2-people", type=int, default=None, metavar="N",
                   help="step 2 also trains on N more people (RUN/dataset_step2: train split "
                        "only, the dataset's seed + 1, as many sentences each as its people; "
                        "default per config: " + ", ".join(f"{k} {v}" for k, v in
                                                          STEP2_PEOPLE.items()) + ")")
    p.add_argument("--step1-more-iters", type=int, default=None, metavar="N",
                   help="with --step2-people: fine-tune step 1 on both datasets for N "
                        "iterations before step 2 (default per config: " + ", ".join(
                            f"{k} {v}" for k, v in STEP1_MORE_ITERS.items()) + "; 0: step 1 "
                        "on the dataset alone)")
    p.add_argument("--eval-sequences", type=int, default=None, metavar="N",
                   help="evaluate on the test split's first N sequences only")
    args = p.parse_args(argv)
    cfg = apply_overrides(get_config(args.config), args.set)
    try:
        ranks = rank_args(cfg, args.nproc)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # Stage times add up over the runs that resumed this one (a stage that was already done
    # adds the few seconds it takes to say so).
    times = {}
    try:
        prev = json.loads((out / "recipe.json").read_text())
        if prev.get("config") == cfg.name:
            times = {k: float(v) for k, v in prev.get("seconds", {}).items()}
    except (OSError, ValueError, AttributeError):
        pass
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT)] + (
        [env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    if args.facekit:
        env["MT_FACEKIT"] = args.facekit

    # SIGTERM or SIGHUP (timeout, systemd, a closed terminal) also ends the running stage:
    # left running, it would keep writing checkpoints that a restarted recipe reads too.
    def end(signum, _frame):
        raise SystemExit(128 + signum)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, end)

    def wait(child):
        try:
            return child.wait()
        except BaseException:   # SystemExit from end(), KeyboardInterrupt
            child.terminate()
            child.wait()
            raise

    def call(cmd, **kw):
        return wait(subprocess.Popen(cmd, **kw))

    def stage(name, fn, started=None):
        t = time.time() if started is None else started
        rc = fn()
        times[name] = round(times.get(name, 0.0) + time.time() - t, 1)
        (out / "recipe.json").write_text(json.dumps({"config": cfg.name, "seconds": times},
                                                    indent=1))
        if rc:
            print(f"recipe: stage {name} failed (exit {rc})", file=sys.stderr)
            sys.exit(rc)

    engines = args.engines or ENGINES.get(cfg.name, ENGINES["default"])
    data = args.data
    if data is None:
        data = str(out / "dataset")
        if not (Path(data) / "dataset.json").is_file():
            sizes = DATASET_SIZES.get(cfg.name, DATASET_SIZES["default"])
            if args.identities:
                sizes = tuple(int(x) for x in args.identities.split(","))
            exe = Path(args.meshtalk)
            if not exe.is_file():
                print(f"error: {exe}: dataset generator not built (build the C++ tree or pass "
                      f"--data DIR)", file=sys.stderr)
                return 2
            cmd = dataset_command(exe, data, sizes, args.seed, args.bank_voices, engines)
            print("recipe:", " ".join(cmd))
            stage("dataset", lambda: call(cmd, env=env))

    people = args.step2_people
    if people is None:
        people = STEP2_PEOPLE.get(cfg.name, 0)
    more = []
    if people < 0:
        print(f"error: --step2-people {people}: must be 0 or more", file=sys.stderr)
        return 2
    fine_iters = args.step1_more_iters
    if fine_iters is None:
        fine_iters = STEP1_MORE_ITERS.get(cfg.name, 0) if people > 0 else 0
    if fine_iters < 0 or (fine_iters > 0 and people == 0):
        print(f"error: --step1-more-iters {fine_iters}: must be 0 or more, and needs "
              f"--step2-people (now {people})", file=sys.stderr)
        return 2
    if fine_iters > 0 and (out / "step1.ckpt").is_file() and not (
            out / "step1_first" / "step1.ckpt").is_file():
        from .checkpoint import CheckpointError, load_checkpoint
        try:
            old = load_checkpoint(out / "step1.ckpt", "step1")
        except CheckpointError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        if old.get("init_from") is None:   # a run of the recipe before it fine-tuned
            print(f"error: {out / 'step1.ckpt'} is a step 1 on the dataset alone, and "
                  f"--step1-more-iters {fine_iters} fine-tunes step 1 into that file: move it "
                  f"to {out / 'step1_first' / 'step1.ckpt'} to fine-tune it, or pass "
                  f"--step1-more-iters 0", file=sys.stderr)
            return 2
    if people > 0:
        more_dir = out / "dataset_step2"
        more = ["--more-train", str(more_dir)]
        if not (more_dir / "dataset.json").is_file():
            # The dataset's own seed + 1, whichever made it: with its seed, the new people
            # would be the dataset's own (person n of every split has the seed's n-th face).
            sentences = DATASET_SIZES.get(cfg.name, DATASET_SIZES["default"])[3]
            seed, bank, eng = args.seed, args.bank_voices, engines
            try:
                info = json.loads((Path(data) / "dataset.json").read_text())
                sentences = int(info["options"]["sentences_per_identity"])
                seed = int(info["seed"])
                bank = info["options"]["voices"] == "bank"
                eng = ",".join(info["options"].get("engines", ["espeak-ng"]))
            except (OSError, ValueError, KeyError, TypeError):
                pass
            exe = Path(args.meshtalk)
            if not exe.is_file():
                print(f"error: {exe}: dataset generator not built (needed for --step2-people "
                      f"{people}; 0 skips it)", file=sys.stderr)
                return 2
            cmd = dataset_command(exe, more_dir, (people, 0, 0, sentences), seed + 1, bank, eng)
            print("recipe:", " ".join(cmd))
            stage("dataset_step2", lambda: call(cmd, env=env))

    common = ["--config", args.config, "--data", data, "--out", str(out)]
    for s in args.set:
        common += ["--set", s]
    if args.facekit:
        common += ["--facekit", args.facekit]
    if args.device:
        common += ["--device", args.device]
    if args.no_progress:
        common += ["--no-progress"]
    py = [sys.executable, "-m"]
    run = lambda cmd: call(py + cmd, env=env)   # noqa: E731
    # The baseline needs nothing from steps 1 and 2, and on this project's 2-core machine a
    # step-1 iteration takes 1.2 s on one core and hardly less on two: so with 2 or more
    # threads (train.threads, 0: every core) it trains beside them, each on half the threads,
    # which saves the baseline's 40 minutes at the default size. --sequential: one stage after
    # the other.
    # With --nproc the ranks take every core and the stages run one after the other.
    cores = cfg.train.threads or os.cpu_count() or 1
    # The baseline sees the people the model's audio encoder and decoder saw.
    baseline_more = more if fine_iters > 0 else []
    beside = not args.no_baseline and not args.sequential and cores >= 2 and args.nproc == 1
    lane = common + ranks
    baseline_child, baseline_started = None, None
    if beside:
        half = cores // 2
        lane = common + ["--set", f"train.threads={cores - half}"]
        log = out / "baseline.out"
        print(f"recipe: the baseline trains beside steps 1 and 2 on {half} of {cores} threads; "
              f"its output goes to {log}", flush=True)
        baseline_started = time.time()
        with open(log, "ab") as f:
            baseline_child = subprocess.Popen(
                py + ["training.train", "baseline"] + common + baseline_more
                + ["--set", f"train.threads={half}", "--no-progress"],
                env=env, stdout=f, stderr=subprocess.STDOUT)
    try:
        if fine_iters > 0:
            # Step 1 on the dataset, then on both datasets from there; step 2 reads the
            # fine-tuned RUN/step1.ckpt.
            first = out / "step1_first"
            at = lane.index("--out") + 1
            first_lane = lane[:at] + [str(first)] + lane[at + 1:]
            stage("step1", lambda: run(["training.train", "step1"] + first_lane))
            stage("step1_more", lambda: run(
                ["training.train", "step1"] + lane + more
                + ["--init-from", str(first / "step1.ckpt"),
                   "--set", f"train.step1_iters={fine_iters}",
                   "--set", "train.gumbel_anneal=0"]))
        else:
            stage("step1", lambda: run(["training.train", "step1"] + lane))
        stage("step2", lambda: run(["training.train", "step2"] + lane + more))
    except BaseException:
        if baseline_child is not None:
            baseline_child.terminate()
            baseline_child.wait()
        raise
    if beside:
        def baseline_done():
            rc = wait(baseline_child)
            if rc:
                tail = (out / "baseline.out").read_text(errors="replace")[-3000:]
                print(f"recipe: the baseline failed; the end of {out / 'baseline.out'}:\n{tail}",
                      file=sys.stderr)
            return rc
        stage("baseline", baseline_done, started=baseline_started)
    elif not args.no_baseline:
        stage("baseline", lambda: run(["training.train", "baseline"] + lane + baseline_more))
    stage("export", lambda: run(["training.export", "--ckpt", str(out / "step2.ckpt"),
                                 "--out", str(out / "model.pt")]))
    stage("export_int8", lambda: run(["training.export", "--ckpt", str(out / "step2.ckpt"),
                                      "--out", str(out / "model_int8.pt"), "--int8"]))
    if not args.no_baseline:
        stage("export_baseline", lambda: run(["training.export", "--ckpt",
                                              str(out / "baseline.ckpt"),
                                              "--out", str(out / "baseline.pt")]))
        # The shipped baseline (scripts/ship-model.sh): int8, as the float one is 84 MB at the
        # default size.
        stage("export_baseline_int8", lambda: run(["training.export", "--ckpt",
                                                   str(out / "baseline.ckpt"), "--out",
                                                   str(out / "baseline_int8.pt"), "--int8"]))
    split = str(Path(data) / "test")

    def ev():
        cmd = py + ["training.eval", "--model", str(out / "model.pt"), "--data", split, "--json"]
        if not args.no_baseline:
            cmd += ["--baseline", str(out / "baseline.pt")]
        if args.eval_sequences:
            cmd += ["--max-sequences", str(args.eval_sequences)]
        if args.facekit:
            cmd += ["--facekit", args.facekit]
        with open(out / "eval.json", "w") as f:
            return call(cmd, env=env, stdout=f)
    stage("eval", ev)
    res = json.loads((out / "eval.json").read_text())
    print(f"recipe: done in {sum(times.values()):.0f} s; lip error {res['lip_error_mm']:.3f} mm, "
          f"perplexity {res['perplexity']:.3f}; files in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
