"""FMUs in C from one CasADi ``DaeBuilder``: FMI 3.0 model exchange, FMI 3.0 and FMI 2.0
co-simulation.

Every kind is built the same way.  The ``DaeBuilder``'s right-hand side and outputs
become one CasADi function ``f(x, u, p) -> (ode, y)``, generated as C
(``sources/fditk_model.c``); one hand-written runtime (``fditk/fmu/fditk_fmu.c``, copied
to ``sources/``) implements the FMI functions around it:

* model exchange (``"me3"``): the importer integrates ``ode``;
* co-simulation (``"cs3"``, ``"cs2"``): ``doStep`` integrates the states with classic RK4,
  inputs held over the communication step, in ``ceil(H / rk4_step)`` equal substeps
  (``rk4_step`` [s] is a tunable parameter of the FMU).

The binary is compiled with the C compiler (``cc``) and linked with ``-lm``: it needs
nothing but libc and libm at run time.  The sources, the FMI headers and a build
description travel in ``sources/`` so any platform can rebuild it.

Variables (value references): 0 ``time``; the states (``initial="exact"``: their start
values can be set); their derivatives (model exchange); the inputs; the parameters
(``causality="parameter"``, ``variability="tunable"``, with units); the other outputs;
``rk4_step`` (co-simulation).
"""
from __future__ import annotations

import hashlib
import io
import logging
import math
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import casadi as ca

from fditk.errors import FMUError

__all__ = ["KINDS", "FMUVariable", "FMULayout", "fmu_layout", "model_description",
           "write_sources", "build_fmu"]

log = logging.getLogger("fditk")

#: kind -> (FMI version, interface)
KINDS = {"me3": ("3.0", "model exchange"), "cs3": ("3.0", "co-simulation"),
         "cs2": ("2.0", "co-simulation")}

_RUNTIME = Path(__file__).with_name("fditk_fmu.c")


@dataclass
class FMUVariable:
    """One Float64 variable of the FMU."""

    name: str
    vr: int
    kind: str            # time, state, derivative, input, parameter, output, step
    start: float | None = None
    unit: str = ""
    description: str = ""
    min: float | None = None
    max: float | None = None
    of: int | None = None    # a derivative: the state's value reference


@dataclass
class FMULayout:
    """The variables of a plant FMU and the CasADi function behind them."""

    ident: str
    variables: list = field(default_factory=list)
    f: ca.Function | None = None
    y_vr: list = field(default_factory=list)
    deps: dict = field(default_factory=dict)   # vr -> value references it depends on
    nx: int = 0
    nu: int = 0
    np: int = 0
    description: str = ""

    def of_kind(self, kind):
        return [v for v in self.variables if v.kind == kind]

    def first_vr(self, kind):
        vs = self.of_kind(kind)
        return vs[0].vr if vs else None


def _c_name(ident):
    """The C (and CasADi) name of the model's function: a letter first, no double ``_``."""
    return re.sub(r"_+", "_", f"fditk_{ident}_rhs")


def _meta(dae, name, what, default=None):
    try:
        v = getattr(dae, what)(name)
    except Exception:         # DaeBuilder raises RuntimeError for attributes it lacks
        return default
    if isinstance(v, (list, tuple)):
        v = v[0] if v else default
    return v


def _finite(v):
    return None if v is None or not math.isfinite(float(v)) else float(v)


def fmu_layout(dae: ca.DaeBuilder, ident: str, *, rk4_step: float = 1e-3,
               description: str = "") -> FMULayout:
    """The FMU variables of a ``DaeBuilder`` and its function ``f(x, u, p) -> (ode, y)``.

    Parameters
    ----------
    dae : casadi.DaeBuilder
        States (``dae.x()``), inputs (``dae.u()``), parameters (``dae.p()``) and outputs
        (``dae.y()``, states among them), with their start values, units, descriptions
        and bounds.
    ident : str
        The model identifier (a C identifier); it names the C function.
    rk4_step : float, s
        Default of the co-simulation parameter ``rk4_step``.
    """
    if not (rk4_step > 0 and math.isfinite(rk4_step)):
        raise FMUError(f"rk4_step={rk4_step!r} s must be finite and positive (e.g. 1e-3)")
    xs, us, ps, ys = list(dae.x()), list(dae.u()), list(dae.p()), list(dae.y())
    try:
        f = dae.create(_c_name(ident), ["x", "u", "p"], ["ode", "y"])
    except RuntimeError as exc:
        raise FMUError(f"the plant's DaeBuilder cannot be made one ODE function: {exc}") \
            from None
    try:
        f = f.expand()
    except RuntimeError:         # MX operations without an SX form: keep the MX graph
        pass
    lay = FMULayout(ident, f=f, nx=len(xs), nu=len(us), np=len(ps), description=description)
    V = lay.variables
    V.append(FMUVariable("time", 0, "time", unit="s"))

    def add(name, kind, **kw):
        var = FMUVariable(name, len(V), kind, **kw)
        V.append(var)
        return var

    def info(n):
        return dict(unit=_meta(dae, n, "unit", "") or "",
                    description=_meta(dae, n, "description", "") or "",
                    min=_finite(_meta(dae, n, "min")), max=_finite(_meta(dae, n, "max")))

    state_vr = {}
    for n in xs:
        state_vr[n] = add(n, "state", start=float(_meta(dae, n, "start", 0.0) or 0.0),
                          **info(n)).vr
    for n in xs:
        unit = info(n)["unit"]
        add(f"der({n})", "derivative", of=state_vr[n], unit=f"{unit}/s" if unit else "")
    for n in us:
        add(n, "input", start=float(_meta(dae, n, "start", 0.0) or 0.0), **info(n))
    for n in ps:
        add(n, "parameter", start=float(_meta(dae, n, "start", 0.0)), **info(n))
    outs = [n for n in ys if n not in state_vr]
    out_vr = {n: add(n, "output", **info(n)).vr for n in outs}
    lay.y_vr = [state_vr.get(n, out_vr.get(n)) for n in ys]
    # which knowns (states, inputs, parameters) each derivative and output depends on
    known = [[state_vr[n] for n in xs], [v.vr for v in lay.of_kind("input")],
             [v.vr for v in lay.of_kind("parameter")]]
    ders = [v.vr for v in lay.of_kind("derivative")]
    for i_out, targets in ((0, ders), (1, lay.y_vr)):
        for i_in, vrs in enumerate(known):
            if not vrs or not targets:
                continue
            sp = f.sparsity_jac(i_in, i_out)
            rows, cols = sp.get_triplet()
            for r, c in zip(rows, cols):
                lay.deps.setdefault(targets[r], set()).add(vrs[c])
    for vr in state_vr.values():          # a state output is the state itself
        lay.deps[vr] = {vr}
    add("rk4_step", "step", start=float(rk4_step), unit="s", min=0.0,
        description="co-simulation: largest RK4 step; a longer communication step is "
                    "split into equal substeps")
    return lay


def _config_header(lay: FMULayout, kind: str, guid: str) -> str:
    fmi, interface = KINDS[kind]
    nv = len(lay.variables)
    first = {k: lay.first_vr(k) for k in ("state", "derivative", "input", "parameter",
                                          "output", "step")}
    vr_x = first["state"] if first["state"] is not None else 1
    vr_dx = first["derivative"] if first["derivative"] is not None else vr_x
    vr_u = first["input"] if first["input"] is not None else vr_dx + lay.nx
    vr_p = first["parameter"] if first["parameter"] is not None else vr_u + lay.nu
    vr_y = first["output"] if first["output"] is not None else vr_p + lay.np
    starts = ", ".join(repr(float(v.start or 0.0)) for v in lay.variables)
    lows = ", ".join("-HUGE_VAL" if v.min is None else repr(float(v.min)) for v in lay.variables)
    highs = ", ".join("HUGE_VAL" if v.max is None else repr(float(v.max)) for v in lay.variables)
    yvr = ", ".join(str(v) for v in lay.y_vr) or "0"
    return "\n".join([
        f"/* generated by fditk: {lay.ident}, FMI {fmi} {interface} */",
        "#ifndef FDITK_CONFIG_H", "#define FDITK_CONFIG_H",
        f"#define FDITK_FMI {fmi[0]}", f"#define FDITK_CS {int(kind != 'me3')}",
        f'#define FDITK_GUID "{guid}"',
        f"#define FDITK_NX {lay.nx}", f"#define FDITK_NV {nv}",
        f"#define FDITK_NYF {len(lay.y_vr)}",
        f"#define FDITK_VR_X {vr_x}", f"#define FDITK_VR_DX {vr_dx}",
        f"#define FDITK_VR_U {vr_u}", f"#define FDITK_VR_P {vr_p}",
        f"#define FDITK_VR_Y {vr_y}", f"#define FDITK_VR_STEP {first['step']}",
        f"#define FDITK_F {_c_name(lay.ident)}",
        f"#define FDITK_F_WORK {_c_name(lay.ident)}_work",
        f"static const double fditk_start[FDITK_NV] = {{{starts}}};",
        "/* the declared min and max of each variable: a setter refuses values outside */",
        f"static const double fditk_min[FDITK_NV] = {{{lows}}};",
        f"static const double fditk_max[FDITK_NV] = {{{highs}}};",
        f"static const int fditk_y_vr[FDITK_NYF + 1] = {{{yvr}}};",
        "#endif", ""])


def write_sources(lay: FMULayout, kind: str, guid: str, folder) -> list:
    """Write the C sources and FMI headers of one FMU kind into ``folder``; returns the
    ``.c`` files to compile."""
    import fmpy

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator("fditk_model.c", {"with_header": True})
    cg.add(lay.f)
    cg.generate(str(folder) + "/")
    (folder / "fditk_config.h").write_text(_config_header(lay, kind, guid))
    shutil.copy(_RUNTIME, folder / "fditk_fmu.c")
    inc = Path(fmpy.__file__).parent / "c-code"
    heads = (["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"]
             if kind == "cs2" else
             ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"])
    for h in heads:
        if not (inc / h).is_file():
            raise FMUError(f"fmpy's FMI header {h} is missing in {inc}; reinstall fmpy")
        shutil.copy(inc / h, folder / h)
    if kind != "cs2":
        (folder / "buildDescription.xml").write_text(_build_description(lay.ident))
    return [folder / "fditk_fmu.c", folder / "fditk_model.c"]


def _build_description(ident):
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{ident}">\n'
            '    <SourceFileSet language="C99">\n'
            '      <SourceFile name="fditk_fmu.c"/>\n'
            '      <SourceFile name="fditk_model.c"/>\n'
            '    </SourceFileSet>\n'
            '    <Library name="m"/>\n'
            '  </BuildConfiguration>\n'
            '</fmiBuildDescription>\n')


def _compile(sources, out: Path, include: Path):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise FMUError("no C compiler (cc or gcc) found; install gcc to export FMUs")
    cmd = [cc, "-shared", "-fPIC", "-O2", "-std=c99", f"-I{include}", *map(str, sources),
           "-o", str(out), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FMUError("compiling the FMU sources failed: "
                       + (proc.stderr.strip().splitlines() or ["no output"])[-1])


def _attr(v: FMUVariable, fmi: str, kind: str) -> str:
    """causality, variability, initial of one variable."""
    if v.kind == "time":
        return 'causality="independent" variability="continuous"'
    if v.kind == "state":
        return 'causality="output" variability="continuous" initial="exact"'
    if v.kind == "derivative":
        return 'causality="local" variability="continuous" initial="calculated"'
    if v.kind == "input":
        return 'causality="input" variability="continuous"'
    if v.kind in ("parameter", "step"):
        return 'causality="parameter" variability="tunable" initial="exact"'
    return 'causality="output" variability="continuous" initial="calculated"'


def _num(x):
    return repr(float(x))


def model_description(lay: FMULayout, kind: str, guid: str, *, model_name: str,
                      stop_time: float = 10.0, step: float = 1e-3) -> str:
    """``modelDescription.xml`` of one FMU kind."""
    fmi, interface = KINDS[kind]
    me = kind == "me3"
    vars_ = [v for v in lay.variables
             if not (me and v.kind == "step") and not (not me and v.kind == "derivative")
             and not (fmi == "2.0" and v.kind == "time")]
    units = sorted({v.unit for v in vars_ if v.unit})
    q = quoteattr
    out = ['<?xml version="1.0" encoding="UTF-8"?>']
    head = (f'fmiVersion="{fmi}" modelName={q(model_name)} '
            f'description={q(lay.description or model_name)} generationTool="fditk" '
            'variableNamingConvention="structured"')
    if fmi == "2.0":
        out.append(f'<fmiModelDescription {head} guid="{guid}" numberOfEventIndicators="0">')
        out.append(f'  <CoSimulation modelIdentifier="{lay.ident}" '
                   'canHandleVariableCommunicationStepSize="true" '
                   'canNotUseMemoryManagementFunctions="true">')
        out.append('    <SourceFiles>')
        out += ['      <File name="fditk_fmu.c"/>', '      <File name="fditk_model.c"/>']
        out.append('    </SourceFiles>')
        out.append('  </CoSimulation>')
    else:
        out.append(f'<fmiModelDescription {head} instantiationToken="{guid}">')
        if me:
            out.append(f'  <ModelExchange modelIdentifier="{lay.ident}" '
                       'needsCompletedIntegratorStep="false"/>')
        else:
            out.append(f'  <CoSimulation modelIdentifier="{lay.ident}" '
                       'canHandleVariableCommunicationStepSize="true" '
                       'providesIntermediateUpdate="false" hasEventMode="false"/>')
    if units:
        out.append('  <UnitDefinitions>')
        out += [f'    <Unit name={q(u)}/>' for u in units]
        out.append('  </UnitDefinitions>')
    out.append(f'  <DefaultExperiment startTime="0.0" stopTime="{_num(stop_time)}" '
               f'stepSize="{_num(step)}"/>')
    out.append('  <ModelVariables>')
    index = {}
    for i, v in enumerate(vars_, start=1):
        index[v.vr] = i
        extra = ""
        if v.description:
            extra += f" description={q(v.description)}"
        typ = ""
        if v.unit:
            typ += f" unit={q(v.unit)}"
        if v.min is not None:
            typ += f' min="{_num(v.min)}"'
        if v.max is not None:
            typ += f' max="{_num(v.max)}"'
        if v.start is not None and v.kind in ("state", "input", "parameter", "step"):
            typ += f' start="{_num(v.start)}"'
        if fmi == "2.0":
            der = f' derivative="{index[v.of]}"' if v.kind == "derivative" else ""
            out.append(f'    <ScalarVariable name={q(v.name)} valueReference="{v.vr}" '
                       f'{_attr(v, fmi, kind)}{extra}><Real{typ}{der}/></ScalarVariable>')
        else:
            der = f' derivative="{v.of}"' if v.kind == "derivative" else ""
            out.append(f'    <Float64 name={q(v.name)} valueReference="{v.vr}" '
                       f'{_attr(v, fmi, kind)}{extra}{typ}{der}/>')
    out.append('  </ModelVariables>')
    out.append('  <ModelStructure>')
    outputs = [v for v in vars_ if v.kind in ("state", "output")]
    ders = [v for v in vars_ if v.kind == "derivative"]
    initial = [v for v in vars_ if v.kind in ("output", "derivative")]
    kinds = {v.vr: v.kind for v in vars_}

    def dep(v, initial_unknown=False):
        allowed = ("state", "input") + (("parameter", "step") if initial_unknown else ())
        ds = sorted(d for d in lay.deps.get(v.vr, ()) if kinds.get(d) in allowed)
        if fmi == "2.0":
            ds = sorted(index[d] for d in ds)
        return f' dependencies="{" ".join(map(str, ds))}"'

    if fmi == "2.0":
        out.append('    <Outputs>')
        out += [f'      <Unknown index="{index[v.vr]}"{dep(v)}/>' for v in outputs]
        out.append('    </Outputs>')
        if initial:
            out.append('    <InitialUnknowns>')
            out += [f'      <Unknown index="{index[v.vr]}"{dep(v, True)}/>' for v in initial]
            out.append('    </InitialUnknowns>')
    else:
        out += [f'    <Output valueReference="{v.vr}"{dep(v)}/>' for v in outputs]
        out += [f'    <ContinuousStateDerivative valueReference="{v.vr}"{dep(v)}/>'
                for v in ders]
        out += [f'    <InitialUnknown valueReference="{v.vr}"{dep(v, True)}/>'
                for v in initial]
    out.append('  </ModelStructure>')
    out.append('</fmiModelDescription>')
    return "\n".join(out) + "\n"


def _platform_dir(fmi: str) -> str:
    import fmpy

    return fmpy.platform if fmi == "2.0" else fmpy.platform_tuple


def build_fmu(dae: ca.DaeBuilder, kind: str = "me3", *, ident: str, model_name=None,
              extra: dict | None = None, rk4_step: float = 1e-3,
              description: str = "") -> bytes:
    """The ``.fmu`` archive (bytes) of one kind built from ``dae``.

    Parameters
    ----------
    dae : casadi.DaeBuilder
    kind : {"me3", "cs3", "cs2"}
        FMI 3.0 model exchange, FMI 3.0 co-simulation, FMI 2.0 co-simulation.
    ident : str
        Model identifier (C identifier; names the binary).
    model_name : str, optional
    extra : dict, optional
        File name -> text, stored under ``extra/org.fditk/`` (FMI 3.0) or
        ``resources/`` (FMI 2.0).
    rk4_step : float, s
        Default RK4 step of a co-simulation FMU.
    description : str

    Returns
    -------
    bytes
    """
    if kind not in KINDS:
        raise ValueError(f"kind={kind!r}; choose one of {sorted(KINDS)}")
    fmi = KINDS[kind][0]
    lay = fmu_layout(dae, ident, rk4_step=rk4_step, description=description)
    with tempfile.TemporaryDirectory(prefix="fditk-fmu-") as tmp:
        src = Path(tmp) / "sources"
        files = write_sources(lay, kind, "GUID-PLACEHOLDER", src)
        digest = hashlib.sha256()
        for p in sorted(src.iterdir()):
            digest.update(p.name.encode() + p.read_bytes())
        digest.update(kind.encode())
        guid = "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"
        cfg = src / "fditk_config.h"
        cfg.write_text(cfg.read_text().replace("GUID-PLACEHOLDER", guid))
        so = Path(tmp) / f"{ident}.so"
        _compile(files, so, src)
        xml = model_description(lay, kind, guid, model_name=model_name or ident,
                                step=min(1e-3, rk4_step) if kind == "me3" else 1e-3)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml)
            z.write(so, f"binaries/{_platform_dir(fmi)}/{ident}.so")
            for p in sorted(src.iterdir()):
                z.write(p, f"sources/{p.name}")
            where = "resources" if fmi == "2.0" else "extra/org.fditk"
            for name, text in (extra or {}).items():
                z.writestr(f"{where}/{name}", text)
    return buf.getvalue()
