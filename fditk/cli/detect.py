"""``fditk detect`` and ``fditk isolability``: parse, call the library, print, write."""
from __future__ import annotations

import argparse
import warnings

from fditk.cli.common import (
    UserError,
    _load_model_or_robot,
    deprecate,
    log_options,
    read_log,
    write_result_json,
)


T_SET_HELP = "seconds above threshold before a fault is declared (default 0.02)"
T_RESET_HELP = "seconds below threshold before it is cleared (default 0.03)"

#: The manual design's defaults (``--no-auto``, ``--nominal-until`` or ``--design``).
MANUAL = {"gain": 50.0, "spike_window": 1, "margin": 1.5}


def cmd_detect(args):
    from fditk.errors import JointLimitWarning

    with warnings.catch_warnings():
        # positions past the URDF's limits: a note, once per log and joint (``note``
        # keeps what it printed: the design, the bound and the detection each read a log)
        warnings.simplefilter("always", JointLimitWarning)
        shown, said = warnings.showwarning, set()

        def note(message, category, *a, **k):
            if issubclass(category, JointLimitWarning):
                if str(message) not in said:
                    said.add(str(message))
                    print(f"note: {message}")
            else:
                shown(message, category, *a, **k)

        warnings.showwarning = note
        _detect(args)


def _detect(args):
    from fditk.errors import NominalDataWarning
    from fditk.fdi import detect_log, detection_report

    if (args.nominal_until is None) == (args.nominal is None):
        raise UserError("give exactly one of --nominal-until SECONDS (a fault-free start of "
                        "the log) and --nominal FILE (a fault-free log) for the thresholds")
    if args.auto and args.design:
        raise UserError("--auto designs everything on the nominal logs, --design only K and "
                        "K2: give one of them")
    robot, _ = _load_model_or_robot(args, args.log)
    _read_logs(args, robot)
    auto = args.auto if args.auto is not None else (args.nominal is not None
                                                    and not args.design)
    nominal = args.nominal_logs
    if nominal is not None and len(nominal) == 1:
        nominal = nominal[0]
    chosen = _auto_design(args, robot) if auto else None
    manual = {k: (getattr(args, k) if getattr(args, k) is not None else v)
              for k, v in MANUAL.items()}
    gain, filter_gain, design = manual["gain"], args.filter_gain, None
    if args.design:
        from fditk.fdi.observer_design import design_observer
        from fditk.fdi.pipeline import _as_log

        if args.nominal is None:
            raise UserError("--design chooses the observer on fault-free logs: give them with "
                            "--nominal FILE [FILE ...]")
        design = design_observer(robot, [_as_log(x, robot, "nominal log")
                                         for x in args.nominal_logs],
                                 duration=args.pulse, t_set=args.t_set, margin=manual["margin"],
                                 spike_window=manual["spike_window"], adaptive=args.adaptive)
        print(design.summary())
        gain, filter_gain = design.gain, design.filter_gain
    bound = None
    if args.bound or chosen is not None:
        bound = _bound(args, robot, chosen)
    with warnings.catch_warnings():
        # the summary says it (WARNING: ...), with the rest
        warnings.simplefilter("ignore", NominalDataWarning)
        res = detect_log(robot, args.log_data, nominal=nominal, nominal_until=args.nominal_until,
                         gain=gain, method=args.method, t_set=args.t_set,
                         t_reset=args.t_reset, rule=args.rule, margin=manual["margin"],
                         collision_factor=args.collision_factor, q=args.q,
                         resolution=args.resolution, filter_gain=filter_gain,
                         adaptive=args.adaptive, spike_window=manual["spike_window"],
                         reset_ratio=args.reset_ratio, cusum=args.cusum,
                         compensate={None: False, "linear": True}.get(args.compensate,
                                                                     args.compensate),
                         design=chosen, identify=args.identify, quiet=args.quiet)
    print(res.summary())
    if chosen is not None:
        print(_verdict(args, chosen, bound))
    out = res.to_dict()
    if design is not None:
        out["design"] = design.to_dict()
    if bound is not None:
        out["bound"] = bound.to_dict()
    if args.report:
        out["report"] = str(detection_report(res, args.report))
        print(f"report written to {out['report']}")
    write_result_json(args.json, out)


def _read_logs(args, robot):
    """The log and the nominal logs, read once with --columns / --velocity-from-position
    (``args.log_data``, ``args.nominal_logs``); paths when neither is given (the library
    reads them)."""
    opts = log_options(args)
    if not opts["columns"] and not opts["velocity_from_position"]:
        args.log_data, args.nominal_logs = args.log, args.nominal
        return
    args.log_data = read_log(args, args.log, robot.joint_names, extra=False)
    args.nominal_logs = None if args.nominal is None else \
        [read_log(args, p, robot.joint_names, extra=False) for p in args.nominal]


def _fixed(args) -> dict:
    """The design choices the user gave on the command line (not searched)."""
    fixed = {k: getattr(args, k) for k in ("gain", "filter_gain", "spike_window",
                                           "reset_ratio", "margin")
             if getattr(args, k) is not None}
    if args.adaptive:
        fixed["adaptive"] = True
    if args.cusum:
        fixed["cusum"] = True
    if args.compensate is not None:
        fixed["compensate"] = {"linear": True}.get(args.compensate, args.compensate)
    return fixed


def _nominal_logs(args, robot):
    """The nominal logs (or the log's nominal segment) as logs of the robot's joints."""
    from fditk.fdi.pipeline import nominal_logs

    return nominal_logs(robot, args.log_data, args.nominal_logs, args.nominal_until)


def _auto_design(args, robot):
    """The detector designed on the nominal data (printed), the user's flags kept."""
    import math

    from fditk.fdi.auto import design_detector

    if args.nominal_until is not None and not math.isfinite(args.nominal_until):
        return None                      # detect_log says what is wrong with it
    from fditk.errors import DetectionError

    logs = _nominal_logs(args, robot)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = design_detector(robot, logs, duration=args.pulse, t_set=args.t_set,
                                t_reset=args.t_reset, fixed=_fixed(args),
                                resolution=args.resolution)
    except DetectionError as exc:
        if args.auto:
            raise
        print(f"note: no automatic design ({exc}); the flags' defaults are used "
              "(--no-auto says so)")
        return None
    print(d.summary())
    return d


def _bound(args, robot, chosen):
    from fditk.fdi.bound import detectability_bound

    if args.nominal is None and chosen is None:
        raise UserError("--bound judges the model's error on fault-free logs: give them "
                        "with --nominal FILE [FILE ...] (two or more make it held out)")
    logs = _nominal_logs(args, robot)
    bound = detectability_bound(robot, logs, duration=args.pulse, delay=args.delay,
                                onset_level=args.onset_level)
    print(bound.summary())
    return bound


def _verdict(args, chosen, bound) -> str:
    """How close the chosen detector is to the bound, and when the model's error sets the
    thresholds, the command that lowers them."""
    comp = chosen.options.get("compensate")
    lines = [f"minimum detectable {args.pulse:g} s pulse caught by its end (A50, held out) "
             f"against the bound (any detector on the model's residual, whole pulse A50"
             + ("; the bound is of the residual before the compensation chosen, which can "
                "do better" if comp else "") + "):"]
    for j in chosen.joints:
        b = bound.min_amplitude_50_whole.get(j) if bound is not None else None
        lines.append(f"  {j:20s} {chosen.min_detectable[j]:.3g} N m"
                     + ("" if b is None else f", bound {b:.3g} N m"))
    dom = [j for j in chosen.joints if chosen.model_error_dominates[j]]
    if dom:
        src = f"--model {args.model}" if getattr(args, "model", None) else f"--robot {args.robot}"
        nominal = " ".join(args.nominal) if args.nominal else args.log
        lines.append(
            "note: the thresholds on " + ", ".join(dom) + " are set by the model's error, not "
            "the sensors (" + ", ".join(f"{j} {chosen.thresholds[j]:.3g} N m against "
                                        f"{chosen.noise_threshold[j]:.3g} N m from the noise "
                                        f"alone" for j in dom)
            + "): a better model lowers them, tuning does not. Identify it on the nominal "
            f"logs and detect with it: fditk diagnose {nominal} {src} --links --save-model "
            f"model.toml, then fditk detect {args.log} --model model.toml "
            + (f"--nominal {nominal}" if args.nominal else
               f"--nominal-until {args.nominal_until:g}"))
    return "\n".join(lines)


def cmd_isolability(args):
    from fditk.fdi import isolability_analysis
    from fditk.model.robots import load_robot

    robot = load_robot(args.robot)
    try:
        axes = tuple("xyz".index(a) for a in args.ft_axes.split(",")) if args.ft_sensor else ()
    except ValueError:
        raise UserError(f"--ft-axes {args.ft_axes!r}: give world axes among x, y, z separated "
                        "by commas, e.g. x,z") from None
    res = isolability_analysis(robot, args.ft_sensor, axes or (0, 2))
    print(res.summary())
    write_result_json(args.json, res.to_dict())


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "detect", help="detect and isolate actuator faults and collisions in a log",
        description="Thresholds per joint from fault-free data, dynamic filtering (a residual "
                    "must stay above its threshold for T_set to declare a fault and below it "
                    "for T_reset to clear it), events, and isolation: a fault on one joint is "
                    "an actuator fault; simultaneous residuals on several joints that a "
                    "link's Jacobian explains are a collision on that link (with the force).",
        epilog="examples:\n  fditk detect log.csv --robot panda --nominal-until 5 --json ev.json\n"
               "  fditk detect log.csv --model model.toml --nominal ok.csv --report rep/\n"
               "  fditk detect run5.csv --robot R --nominal run3.csv run4.csv   (designed on "
               "run3, run4)\n"
               "  fditk detect run5.csv --robot R --nominal run3.csv run4.csv --no-auto "
               "--adaptive --spike-window 5 --filter-gain 10 --cusum",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    model_args(sp)
    sp.add_argument("--nominal-until", type=float, metavar="S",
                    help="the log is fault-free up to this time [s]: thresholds from there")
    sp.add_argument("--nominal", metavar="FILE", nargs="+",
                    help="fault-free log file(s) (CSV, Parquet, Feather or ROS bag) for the "
                    "thresholds: other runs of the same robot, other trajectories too (with "
                    "--adaptive the thresholds transfer)")
    sp.add_argument("--filter-gain", type=float, metavar="K2",
                    help="second-order observer: low-pass the residual by K2/(s+K2) [1/s] and "
                    "threshold the filtered residual (rolls velocity noise off)")
    sp.add_argument("--adaptive", action="store_true",
                    help="thresholds that follow the model's error: a constant plus terms in "
                    "|ddq|, |dq|, |tau|, fitted on the nominal data")
    sp.add_argument("--spike-window", type=int, default=None, metavar="N",
                    help="median-filter |r| over N samples (3 or 5: single-sample velocity "
                    "spikes set no threshold and raise no alarm; default: 5 in the automatic "
                    "design, else 1: off)")
    sp.add_argument("--reset-ratio", type=float, metavar="F",
                    help="two-level hysteresis: a fault clears only below F x the threshold, "
                    "0 < F <= 1 (e.g. 0.22 for the slides' 9e-3 / 2e-3)")
    sp.add_argument("--cusum", action="store_true",
                    help="also run a two-sided CUSUM on r/threshold (catches faults below the "
                    "threshold that last), its alarm level set on the nominal data")
    sp.add_argument("--compensate", nargs="?", const="linear", default=None,
                    choices=["linear", "table", "regressor"],
                    help="learn the model's systematic error on the nominal data and take it "
                    "off the residual: 'linear' (default; q̈, q̇, friction, τ, gravity terms of "
                    "each joint), 'table' (a table over the state, two or more --nominal logs) "
                    "or 'regressor' (the model's inertial parameters, rotor inertia, friction, "
                    "offset and actuator gain re-identified)")
    sp.add_argument("--auto", action=argparse.BooleanOptionalAction, default=None,
                    help="design the detector on the nominal data (default with --nominal "
                    "FILE...): observer K, K2, compensation, constant or adaptive thresholds, "
                    "CUSUM and margin chosen by leave-one-log-out (blocks of one log) for the "
                    "smallest --pulse long pulse caught by its end at <= 1 false alarm/min; "
                    "the flags given (--gain, --filter-gain, --adaptive, --cusum, "
                    "--compensate, --spike-window, --reset-ratio, --margin) are kept. "
                    "--no-auto: the flags alone, with their defaults")
    sp.add_argument("--design", action="store_true",
                    help="choose K (and K2) per joint on the --nominal logs to minimise the "
                    "minimum detectable fault of a --pulse long pulse (overrides --gain)")
    sp.add_argument("--pulse", type=float, default=0.3, metavar="S",
                    help="length of the fault --design optimises for [s] (default 0.3)")
    sp.add_argument("--bound", action="store_true",
                    help="print the best any detector can do on this model (fditk.fdi.bound): "
                    "the smallest --pulse long pulse caught within --delay at 1 false "
                    "alarm/min, per joint, from the --nominal logs")
    sp.add_argument("--delay", type=float, default=0.1, metavar="S",
                    help="decision time after a pulse's start for --bound [s] (default 0.1)")
    sp.add_argument("--onset-level", type=float, default=0.0, metavar="NM",
                    help="--bound counts --delay from where the pulse reaches this torque "
                    "[N m] (default 0: from its start)")
    sp.add_argument("--t-set", type=float, default=0.02, metavar="S", help=T_SET_HELP)
    sp.add_argument("--t-reset", type=float, default=0.03, metavar="S", help=T_RESET_HELP)
    sp.add_argument("--rule", choices=["peak", "quantile"], default="peak",
                    help="threshold rule: margin x peak (default) or margin x the --quantile "
                    "quantile of |r| on the fault-free data")
    sp.add_argument("--quantile", dest="q", type=float, default=0.999, metavar="Q",
                    help="quantile of --rule quantile, 0 < Q < 1 (default 0.999)")
    sp.add_argument("--resolution", type=float, default=1e-3, metavar="R",
                    help="thresholds are at least R x each joint's peak fault-free torque, a "
                    "real actuator's torque resolution, which also covers the residual's own "
                    "discretisation error (default 1e-3; 0: no such floor)")
    sp.add_argument("--margin", type=float, default=None, metavar="M",
                    help="threshold = M x the fault-free level, M > 0 (default: chosen by the "
                    "automatic design, else 1.5)")
    sp.add_argument("--collision-factor", type=float, metavar="F",
                    help="second level (collision) = F x the first (contact) level, F >= 1")
    sp.add_argument("--method", choices=["trapezoid", "euler"], default="trapezoid",
                    help="residual discretization (default trapezoid: its error does not "
                    "grow with fast motion)")
    sp.add_argument("--identify", action="store_true",
                    help="name what changed at each event, and how much: the diagnosis' "
                    "effects (actuator gain, torque bias, friction, armature, payload, link "
                    "inertia) the event's hypotheses allow, switched on at its start and "
                    "fitted after it against the model before it; an event after which the "
                    "residual returns to its nominal level is reported as transient")
    sp.add_argument("--quiet-time", dest="quiet", type=float, default=1.0, metavar="S",
                    help="with --identify: seconds the residual must stay nominal after an "
                    "event for it to be transient (default 1)")
    sp.add_argument("--report", metavar="DIR", help="write PNG and report.html here")
    common(sp)
    deprecate(sp, "--q", "--quantile")
    sp.set_defaults(func=cmd_detect, gain=None)

    sp = sub.add_parser(
        "isolability", help="which faults the residuals can detect and isolate",
        description="Structural analysis (after fditspec/fdisspec): the signature table of "
                    "actuator faults, collisions on each link and (with --ft-sensor) F/T sensor "
                    "faults on the momentum residual and the F/T adjoint residual, which faults "
                    "are detectable and isolable, and the isolation matrix for non-concurrent "
                    "faults.",
        epilog="examples:\n  fditk isolability --robot planar_2r\n"
               "  fditk isolability --robot planar_2r --ft-sensor link2 --ft-axes x,z "
               "--json iso.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("--robot", required=True, metavar="NAME|URDF",
                    help="robot short name (fditk robots) or URDF path")
    sp.add_argument("--ft-sensor", metavar="FRAME", help="frame of a force sensor")
    sp.add_argument("--ft-axes", default="x,z", metavar="AXES",
                    help="measured world force axes, among x, y, z separated by commas "
                    "(default x,z)")
    common(sp)
    sp.set_defaults(func=cmd_isolability)
