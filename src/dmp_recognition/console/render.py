"""Rich renderables of the console panels from a :class:`~dmp_recognition.console.state.Snapshot` (no textual).

Each ``render_*`` function is pure: the same snapshot gives the same text, so tests render to plain strings
with a rich ``Console`` and the app puts the renderables into its widgets. Positions are shown in metres,
joint angles in degrees (the ROS topics carry radians).
"""

from __future__ import annotations

import io
import math
import time

from rich.bar import Bar
from rich.console import Console, Group, RenderableType
from rich.table import Table
from rich.text import Text

BAR_WIDTH = 28
_BAR_CONSOLE = Console(width=1000, color_system=None, file=io.StringIO())  # renders rich bars to plain cells
LEVEL_STYLE = {"OK": "green", "WARN": "yellow", "ERROR": "bold red", "STALE": "red", "": "dim"}
LOG_STYLE = {"info": "", "ok": "green", "warn": "yellow", "error": "bold red"}
STATE_STYLE = {"IDLE": "dim", "OBSERVING": "bold cyan", "DECIDED": "bold green", "REJECTED": "yellow"}
NODE_STYLE = {"up": "green", "missing": "yellow", "dead": "bold red", "unknown": "dim"}
RATE_TOLERANCE = 0.2  # relative deviation from the expected mocap rate shown as a warning


def bar_text(value: float, width: int = BAR_WIDTH) -> str:
    """A horizontal bar of ``width`` cells for ``value`` in [0, 1], drawn by :class:`rich.bar.Bar` (eighth-cell
    resolution; NaN: empty). Plain cells, so that the bar lines stay one cheap ``Text`` redrawn at the input rate."""
    v = min(max(float(value), 0.0), 1.0) if math.isfinite(value) else 0.0
    segments = _BAR_CONSOLE.render(
        Bar(size=1.0, begin=0.0, end=v, width=width), _BAR_CONSOLE.options.update(width=width)
    )
    return "".join(seg.text for seg in segments if seg.text != "\n")


def _age(age: float | None) -> str:
    return "never" if age is None else f"{age:.1f} s ago"


def _kv(table: Table, key: str, value, style: str = "") -> None:
    table.add_row(Text(key, style="bold"), value if isinstance(value, Text) else Text(str(value), style=style))


def _grid() -> Table:
    t = Table.grid(padding=(0, 1))
    t.add_column(no_wrap=True)
    t.add_column(overflow="fold")
    return t


def render_status(link, client: str = "") -> Text:
    """One line: master and nodes."""
    t = Text()
    if link.master == "up":
        t.append(f"ROS master {link.master_uri} ", style="green")
    elif link.master == "down":
        t.append(f"ROS master {link.master_uri} NOT REACHABLE", style="bold red")
        t.append(" - is the stack running (roscore / make demo)? ", style="red")
    else:
        t.append(f"ROS master {link.master_uri or client}: checking ", style="dim")
    if not link.ros_ready and link.master == "up":
        t.append(f"[{link.ros_detail}] ", style="yellow")
    for role, node in link.nodes.items():
        t.append(" | ")
        t.append(f"{role} {node.name}: ", style="bold")
        t.append(
            node.state.upper() if node.state in ("dead", "missing") else node.state,
            style=NODE_STYLE.get(node.state, ""),
        )
    return t


def _down_note(link, role: str) -> Text | None:
    if link.master == "down":
        return Text("ROS master not reachable: values below are the last received", style="bold red")
    node = link.nodes.get(role)
    if node is not None and node.state in ("missing", "dead"):
        what = "died" if node.state == "dead" else "is not running"
        return Text(f"{role} {node.name} {what} ({node.detail}): values below are the last received", style="bold red")
    return None


def render_mocap(snap) -> Group:
    """Mocap input panel: rate, markers visible, drops, the recognizer's input and driver diagnostics."""
    m = snap.mocap
    parts: list[RenderableType] = []
    note = _down_note(snap.link, "recognizer")
    if note is not None:
        parts.append(note)
    g = _grid()
    if m.frames == 0:
        _kv(g, "Frames", "none yet (recognizer ~marker_frames)", "yellow")
    else:
        ok = abs(m.rate_hz - m.expected_rate_hz) <= RATE_TOLERANCE * m.expected_rate_hz
        style = "bold red" if m.stale else ("green" if ok else "yellow")
        rate = (
            f"STALE: no frame for {m.age:.1f} s"
            if m.stale
            else f"{m.rate_hz:5.1f} Hz (expected {m.expected_rate_hz:g})"
        )
        _kv(g, "Rate", rate, style)
        _kv(g, "Frames", f"{m.frames} ({_age(m.age)})")
        _kv(g, "Visible", f"{m.visible}/{m.total} markers", "green" if m.visible == m.total else "yellow")
        for mk in m.markers:
            pos = ("  ".join(f"{v:+.3f}" for v in mk.position) + " m") if mk.visible else "not visible"
            _kv(g, f"  {mk.name}", Text(("● " if mk.visible else "○ ") + pos, style="" if mk.visible else "yellow"))
        _kv(
            g,
            "Drops",
            f"{m.drops} frames ({m.drops_window} in the last window), {m.restarts} driver restarts",
            "yellow" if m.drops_window else "",
        )
    if m.input_level:
        _kv(g, "Input", Text(f"{m.input_level} {m.input_message}", style=LEVEL_STYLE.get(m.input_level, "")))
        up = m.input_values.get("Dropped upstream (sequence gaps)")
        here = m.input_values.get("Dropped here (queue overflow)")
        if up is not None or here is not None:
            _kv(g, "Dropped", f"upstream {up or 0}, in the recognizer {here or 0}")
    if m.driver_level:
        v = m.driver_values
        extra = f" ({v.get('Device input rate (Hz)', '?')} Hz)" if v.get("Device input rate (Hz)") else ""
        _kv(g, "Driver", Text(f"{m.driver_level} {m.driver_message}{extra}", style=LEVEL_STYLE.get(m.driver_level, "")))
    parts.append(g)
    return Group(*parts)


def render_bars(bars, live: bool, width: int = BAR_WIDTH) -> Text:
    """One line per hypothesis: ``behaviour/object``, bar, signal value; the highest in bold (plain ``Text``:
    redrawn at the input rate, it must be cheap)."""
    t = Text(no_wrap=True, overflow="crop")
    top = max((b.signal for b in bars), default=math.nan)
    labels = [f"{b.behaviour}/{b.object}" for b in bars]
    pad = max((len(s) for s in labels), default=0)
    for k, (b, label) in enumerate(zip(bars, labels)):
        best = live and b.signal == top
        style = ("bold green" if best else "cyan") if live else "dim"
        if k:
            t.append("\n")
        t.append(label.ljust(pad), style="bold" if best else "")
        t.append(" ")
        t.append(bar_text(b.signal, width), style=style)
        t.append(f" {b.signal:.3f}", style=style)
    return t


def decision_text(d) -> Text:
    """The decision line: label, ratio, time since onset and, once known, the percent of the motion."""
    if d is None:
        return Text("none yet", style="dim")
    t = Text()
    t.append(f"episode {d.episode}: ", style="bold")
    t.append(f"{d.behaviour} on {d.object}", style="bold green")
    t.append(f"  ratio {d.ratio:.2f} (Upsilon {d.threshold:g})  at {d.latency:.3f} s after onset  ")
    if d.status == "final" and d.percent is not None:
        t.append(f"= {d.percent:.0f} % of the motion ({d.motion_duration:.2f} s)", style="bold")
    elif d.status == "unknown":
        t.append(f"(% of motion unknown: {d.end_reason})", style="dim")
    elif d.status == "retracted":
        t.append("RETRACTED: no known action (the motion ended where no known behaviour ends)", style="bold red")
    else:
        t.append("(% of motion when the episode ends)", style="dim")
    clock = time.strftime("%H:%M:%S", time.localtime(d.wall))
    t.append(f"  [{clock}]", style="dim")
    return t


def render_recognition_info(snap) -> Group:
    """Top of the recognition panel: a note when the recognizer is down, Upsilon, mode, model."""
    r = snap.recognition
    parts = []
    note = _down_note(snap.link, "recognizer")
    if note is not None:
        parts.append(note)
    info = Text()
    info.append("Upsilon ", style="bold")
    info.append("?" if r.threshold is None else f"{r.threshold:g}")
    info.append("   mode ", style="bold")
    info.append(r.mode or "?")
    info.append("   model ", style="bold")
    info.append(r.model or "?")
    if r.behaviours:
        info.append(f" ({', '.join(r.behaviours)})")
    if r.pending_change:
        info.append("  [change pending: applies at episode end]", style="yellow")
    parts.append(info)
    return Group(*parts)


def render_recognition_live(snap, width: int = BAR_WIDTH) -> Text:
    """The part redrawn at the input rate: episode, state, time since onset, and one bar per hypothesis."""
    r = snap.recognition
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append("Episode ", style="bold")
    t.append(f"{r.episode} ")
    t.append(r.state, style=STATE_STYLE.get(r.state, ""))
    if r.state in ("OBSERVING", "DECIDED"):
        t.append(f"  {r.elapsed:.2f} s since onset, {r.frames} frames")
    rate = "STALE" if r.stale and r.messages else f"{r.rate_hz:.1f} Hz"
    t.append(f"   signals {rate}" if r.messages else "   no signals yet", style="yellow" if r.stale else "dim")
    t.append("\n")
    if r.bars:
        if not r.bars_live:
            t.append(f"last signals of episode {r.bars_episode}:\n", style="dim")
        t.append_text(render_bars(r.bars, r.bars_live, width))
    else:
        t.append("no hypotheses yet (bars appear at the next motion onset)", style="dim")
    return t


def render_recognition_decision(snap) -> Group:
    """Bottom of the recognition panel: the last decision and the last ended episode."""
    r = snap.recognition
    dl = Text("Decision  ", style="bold")
    dl.append_text(decision_text(r.decision))
    parts = [dl]
    if r.last_episode:
        parts.append(Text(f"Last      {r.last_episode}", style="dim"))
    return Group(*parts)


def render_recognition(snap, width: int = BAR_WIDTH) -> Group:
    """Recognition panel: Upsilon and model, episode state, the bars and the decision."""
    return Group(render_recognition_info(snap), render_recognition_live(snap, width), render_recognition_decision(snap))


def render_robot(snap, max_joints: int = 24, columns: int = 2) -> Group:
    """Robot panel: backend, armed, e-stop, reaction step, face, joint states (degrees, in ``columns``)."""
    rb = snap.robot
    parts: list[RenderableType] = []
    note = _down_note(snap.link, "controller")
    if note is not None:
        parts.append(note)
    g = _grid()
    _kv(g, "Backend", rb.backend or "?")
    armed = {
        True: Text("ARMED", style="bold green"),
        False: Text("disarmed", style="yellow"),
        None: Text("unknown", style="dim"),
    }[rb.armed]
    _kv(g, "Armed", armed)
    if rb.estopped:
        _kv(g, "E-stop", Text(f"LATCHED {rb.estop_reason}".strip(), style="bold white on red"))
    else:
        _kv(
            g,
            "E-stop",
            Text("clear" if rb.estopped is False else "unknown", style="green" if rb.estopped is False else "dim"),
        )
    if rb.safety_level:
        _kv(g, "Safety", Text(f"{rb.safety_level} {rb.safety_message}", style=LEVEL_STYLE.get(rb.safety_level, "")))
    _kv(g, "Reaction", rb.reaction or "idle", "bold" if rb.reaction else "dim")
    if rb.step:
        _kv(g, "Step", rb.step, "cyan")
    if rb.last_event:
        _kv(g, "Last", rb.last_event, "dim")
    if rb.face:
        _kv(g, "Face", rb.face)
    if rb.joints:
        _kv(g, "Joints", f"{len(rb.joints)} at {rb.joint_rate_hz:.0f} Hz ({_age(rb.joint_age)}), degrees")
    else:
        _kv(g, "Joints", "no joint states yet", "dim")
    parts.append(g)
    if rb.joints:
        columns = max(1, int(columns))
        jt = Table.grid(padding=(0, 1))
        for _ in range(columns):
            jt.add_column(no_wrap=True)
            jt.add_column(justify="right", no_wrap=True)
        shown = rb.joints[:max_joints]
        rows = -(-len(shown) // columns)
        for k in range(rows):
            row = []
            for c in range(columns):
                i = k + c * rows
                row += [shown[i].name, f"{math.degrees(shown[i].position):+7.1f}"] if i < len(shown) else ["", ""]
            jt.add_row(*row)
        parts.append(jt)
        if len(rb.joints) > max_joints:
            parts.append(Text(f"... {len(rb.joints) - max_joints} more joints", style="dim"))
    return Group(*parts)


def render_workflow(snap, width: int = BAR_WIDTH) -> Group:
    """Recording and training: label, folder, phase, progress."""
    rec, tr, sel = snap.recording, snap.training, snap.selection
    a = Text()
    a.append("Record ", style="bold")
    a.append(f"{sel.behaviour or '?'} on {sel.object or '?'}", style="bold cyan")
    a.append(f"  (b: {'/'.join(sel.behaviours) or '-'}  o: {'/'.join(sel.objects) or '-'})", style="dim")
    a.append(f"  folder {rec.folder} ({rec.trials} trials)  ")
    if rec.source and rec.phase in ("settling", "waiting", "moving"):
        a.append(f"[{rec.source}]  ", style="dim")
    style = {
        "settling": "yellow",
        "waiting": "yellow",
        "moving": "bold cyan",
        "saving": "cyan",
        "done": "green",
        "failed": "bold red",
        "cancelled": "yellow",
    }.get(rec.phase, "dim")
    a.append(rec.phase.upper() if rec.phase != "idle" else "idle (n: record the next motion)", style=style)
    if rec.phase in ("settling", "waiting", "moving"):
        a.append(f"  {rec.frames} frames, speed {rec.speed:.3f} m/s")
    if rec.message and rec.phase != "idle":
        a.append(f"  {rec.message}", style=style if rec.phase in ("failed", "done") else "")
    c = render_counts(rec.counts, sel.behaviours, sel.objects, rec.min_per_class)
    b = Text()
    b.append("Train  ", style="bold")
    if tr.phase == "idle":
        b.append("idle (t: retrain from the trial folder and switch the recognizer)", style="dim")
    else:
        st = {"done": "green", "failed": "bold red", "cancelled": "yellow"}.get(tr.phase, "cyan")
        b.append(tr.phase.upper(), style=st)
        if tr.phase in ("starting", "running"):
            b.append("  ")
            b.append(bar_text(tr.progress, width), style="cyan")
            b.append(f" {100 * tr.progress:5.1f} %  {tr.done}/{tr.total} epochs  {tr.elapsed:.0f} s")
        if tr.message:
            b.append(f"  {tr.message}", style=st if tr.phase != "running" else "")
    return Group(a, c, b)


def render_counts(counts: dict, behaviours: list, objects: list, minimum: int) -> Text:
    """Demonstrations per behaviour and object in the trial folder, those below ``minimum`` in yellow."""
    from dmp_recognition.console.trial_folder import MIN_PER_CLASS_REASON

    t = Text(no_wrap=True, overflow="ellipsis")
    t.append("Demos  ", style="bold")
    keys = [(b, o) for b in behaviours for o in objects]
    keys += sorted(k for k in counts if k not in keys)
    if not keys:
        t.append("no labels yet", style="dim")
        return t
    for b, o in keys:
        n = counts.get((b, o), 0)
        t.append(f"{b}/{o} ")
        t.append(f"{n}", style="green" if minimum and n >= minimum else ("yellow" if minimum else ""))
        t.append("  ")
    if minimum:
        t.append(f"(recommended >= {minimum} each: {MIN_PER_CLASS_REASON})", style="dim")
    return t


def render_log_entry(e) -> Text:
    """One event log line: time, source, text coloured by level."""
    t = Text(time.strftime("%H:%M:%S", time.localtime(e.wall)) + f".{int(e.wall * 10) % 10} ", style="dim")
    t.append(f"{e.source:<10} ", style="bold")
    t.append(e.text, style=LOG_STYLE.get(e.level, ""))
    return t


def render_plain(snap, width: int = 120) -> str:
    """Every panel as plain text (``operator_console --status``, tests)."""
    from rich.console import Console

    console = Console(width=width, record=True, color_system=None, force_terminal=False)
    with console.capture() as cap:
        console.print(render_status(snap.link))
        for title, body in (
            ("Mocap input", render_mocap(snap)),
            ("Recognition", render_recognition(snap)),
            ("Robot", render_robot(snap)),
            ("Recording / training", render_workflow(snap)),
        ):
            console.rule(title)
            console.print(body)
    return cap.get()
