"""``fditk bank learn`` and ``fditk bank isolate``: parse, call the bank, print its
``summary()``, write its ``to_dict()``."""
from __future__ import annotations

import argparse
from pathlib import Path

from fditk.cli.common import UserError, deprecate
from fditk.errors import BankError

#: Flags of the bank's parameters whose library name is not the option's ``dest``.
_FLAGS = {"n_centers": "--centers"}


def _in_flags(exc: BankError) -> BankError:
    """The bank's error with its parameters spelled as this command's flags (the ones the
    generic mapping of :func:`fditk.cli._flag_words` does not reach)."""
    return BankError(exc.spelled(_FLAGS), parameter=exc.parameters)


def _learn_options(args) -> dict:
    """The ObserverBank keywords given on the command line."""
    kw = {}
    for name in ("observer_gain", "gamma", "sigma", "threshold_margin", "max_neurons",
                 "ridge"):
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    if args.T == "auto":
        kw["T"] = "auto"
    elif args.T is not None:
        try:
            kw["T"] = float(args.T)
        except ValueError:
            raise UserError(f"--fi-window {args.T!r}: give auto or a window in seconds "
                            "(e.g. 0.5)") from None
    kw["model_class"] = args.model_class
    kw["fi_signal"] = args.fi_signal
    if args.centers is not None:
        kw["n_centers"] = args.centers
    if args.input_dynamics not in ("auto", "none"):
        try:
            d, lag = (float(x) for x in args.input_dynamics.split(","))
        except ValueError:
            raise UserError(f"--input-dynamics {args.input_dynamics!r}: give auto, none or "
                            "DELAY,LAG in seconds (e.g. 0.5,0.4)") from None
        kw["input_dynamics"] = {"delay": d, "lag": lag}
    else:
        kw["input_dynamics"] = args.input_dynamics
    if args.sensor_faults:
        kw["sensor_faults"] = [x.strip() for x in args.sensor_faults.split(",") if x.strip()]
    if args.sensor_group:
        kw["sensor_groups"] = [[x.strip() for x in g.split(",") if x.strip()]
                               for g in args.sensor_group]
    return kw


def cmd_bank_learn(args):
    from fditk.bank import ObserverBank, read_training_dir
    from fditk.io import write_json

    if args.out is None:
        raise UserError("give --out BANK.npz, the bank file to write")
    out = Path(args.out)                    # checked by the CLI's output plan
    kw = _learn_options(args)
    bank = ObserverBank(learning=args.learning, merge_rule=args.merge, progress=True,
                        threshold_rule=args.threshold_rule, **kw)
    try:
        from fditk.bank.params import check_params

        check_params(bank)                  # before reading the training logs
    except BankError as exc:
        raise _in_flags(exc) from None
    logs = read_training_dir(args.train_dir)
    print(f"{sum(len(v) for v in logs.values())} training logs in {len(logs)} modes: " +
          ", ".join(f"{m} ({len(v)})" for m, v in logs.items()))
    try:
        bank.fit(logs)
    except BankError as exc:
        raise _in_flags(exc) from None
    bank.save(out, force=args.force)
    print(bank.summary())
    print(f"bank written to {out}")
    if args.json:
        write_json(args.json, bank.to_dict() | {"bank": str(out)})


def cmd_bank_isolate(args):
    from fditk.bank import ObserverBank, isolation_report, read_io_log
    from fditk.io import write_json

    from fditk.bank.params import check_extrapolation

    if args.extrapolation is not None:
        check_extrapolation(args.extrapolation)         # before loading anything
    bank = ObserverBank.load(args.bank)
    if args.extrapolation is not None:
        bank.extrapolation = args.extrapolation
    log = read_io_log(args.log, bank.y_names_, bank.u_names_, extra=False)   # names only
    if log.other_columns:
        print(f"note: columns {sorted(log.other_columns)} ignored")
    res = bank.isolate(log)
    print(res.summary())
    out = res.to_dict()
    if args.report:
        page = isolation_report(res, args.report, f"Fault isolation: {Path(args.log).name}",
                                bank.describe(args.bank))
        print(f"report written to {page}")
        out["report"] = str(page)
    if args.json:
        write_json(args.json, out)


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "bank", help="learned RBF observer bank for fault isolation",
        description="Learn one model per fault mode from training logs (bank learn) and "
                    "isolate the fault of a new log with the bank of observers (bank "
                    "isolate).",
        epilog="examples:\n  fditk bank learn train/ --out bank.npz --json learn.json\n"
               "  fditk bank isolate bank.npz run.csv --report rep/ --json fi.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    bsub = sp.add_subparsers(dest="bank_command", metavar="SUBCOMMAND")
    lp = bsub.add_parser(
        "learn", help="learn one RBF model per fault mode and the FI thresholds",
        description="TRAIN_DIR/<mode>/*.csv are logs (t, y_*, u_* columns) recorded in "
                    "that mode; a folder named 'nominal' is the fault-free mode.  One model "
                    "per mode, of the class the training logs separate best: the paper's "
                    "RBF form dy/dt = f(y) + g(y) u (one local model per log, adaptive "
                    "identifier or batch least squares, merged by maximum neuron "
                    "excitation) or an output-error predictor from the input history; "
                    "thresholds from leave-one-out runs, the FI window from leave-logs-out "
                    "isolation runs, and a separability report (which pairs of modes the "
                    "outputs cannot tell apart).",
        epilog="examples:\n  fditk bank learn train/ --out bank.npz --json learn.json\n"
               "  fditk bank learn train/ --out bank.npz --fi-window 0.5 --observer-gain 5 "
               "--force",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    lp.add_argument("train_dir", metavar="TRAIN_DIR", help="folder of <mode>/*.csv training "
                    "logs (t, y_*, u_* columns); 'nominal' is the fault-free mode")
    lp.add_argument("--out", required=True, metavar="BANK.npz",
                    help="the bank file to write (required)")
    lp.add_argument("--learning", choices=["auto", "adaptive", "batch"], default="auto",
                    help="auto (default): the paper's adaptive identifier, batch least squares "
                    "where its weights do not settle")
    lp.add_argument("--merge", choices=["excitation", "mean", "first"], default="excitation",
                    help="merging of local models (default: maximum excitation, eq. 11)")
    lp.add_argument("--observer-gain", dest="observer_gain", type=float,
                    metavar="A", help="observer gain a [1/s] of the identifier and the FI "
                    "observers (default 5)")
    lp.add_argument("--fi-window", dest="T", metavar="auto|SECONDS",
                    help="FI signal window [s] (default auto: "
                    "chosen among 0.25, 0.5, 1 s by leave-logs-out isolation runs built "
                    "from the training logs)")
    lp.add_argument("--model-class", choices=["auto", "rbf", "oe"], default="auto",
                    help="auto (default): chosen by the training logs' separability; rbf: "
                    "the paper's dy/dt = f(y) + g(y) u; oe: output-error predictor from the "
                    "input history (filtered, delayed inputs and their products)")
    lp.add_argument("--fi-signal", choices=["sum", "component"], default="sum",
                    help="sum (default): one FI signal per mode over the normalised outputs; "
                    "component: the paper's per-output signals and thresholds")
    lp.add_argument("--gamma", type=float, help="adaptive learning rate (default 10)")
    lp.add_argument("--sigma", type=float, help="sigma-modification (default 1e-3)")
    lp.add_argument("--centers", type=int, metavar="N",
                    help="RBF centres per output (default: automatic)")
    lp.add_argument("--max-neurons", type=int, metavar="N", help="neuron budget of the automatic lattice")
    lp.add_argument("--ridge", type=float, help="ridge factor of the batch estimate")
    lp.add_argument("--threshold-margin", type=float, help="threshold = margin x largest "
                    "leave-one-out FI signal (default 1.2)")
    lp.add_argument("--threshold-rule", choices=["peak", "quantile", "robust"],
                    default="peak", help="peak (default), 99.9 %% quantile of the "
                    "leave-one-out FI signals, or robust (per-log peaks without outlier logs)")
    lp.add_argument("--input-dynamics", default="auto", metavar="auto|none|DELAY,LAG",
                    help="actuator dead time and lag: estimate (default), none, or given [s]")
    lp.add_argument("--sensor-faults", metavar="offset[,scale]",
                    help="add sensor-fault hypotheses (constant offset / scale per sensor)")
    lp.add_argument("--sensor-group", action="append", metavar="NAME,NAME",
                    help="outputs one sensor measures together (repeatable; default each "
                    "output alone), e.g. --sensor-group x,z")
    common(lp)
    deprecate(lp, "-o", "--out")
    deprecate(lp, "--a", "--observer-gain")
    deprecate(lp, "--T", "--fi-window")
    lp.set_defaults(func=cmd_bank_learn)
    ip = bsub.add_parser(
        "isolate", help="run the observer bank on a log and isolate the fault",
        description="FI signals of every mode's observer, and the decision rule: a mode is "
                    "isolated while its FI signal alone is below its threshold.  The JSON "
                    "lists one decision each time the isolated mode changes (mode null while "
                    "none is unique).",
        epilog="example:\n  fditk bank isolate bank.npz run.csv --report rep/ --json fi.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ip.add_argument("bank", metavar="BANK.npz", help="a bank file of fditk bank learn")
    ip.add_argument("log", metavar="LOG", help="I/O log file (t, y_*, u_* columns; CSV, "
                    "Parquet or Feather)")
    ip.add_argument("--report", metavar="DIR", help="write fi_signals.png and report.html")
    ip.add_argument("--extrapolation", type=float, metavar="FRACTION",
                    help="allowed share of samples outside the learned region (default 0.02)")
    common(ip)
    ip.set_defaults(func=cmd_bank_isolate)
