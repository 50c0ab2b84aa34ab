"""The textual app of the operator console: panels, event log, command line and key bindings.

The app only renders and routes. The state tells it when a panel changed (:meth:`ConsoleState.add_listener`: a
:class:`StateChanged` message, at most one pending, posted from whichever thread changed the state); the app then
reads :meth:`ConsoleState.snapshot` and redraws the panels whose data changed — the recognition bars and the event
log at most at ``display.refresh_rate``, the other panels at most at ``display.panel_rate`` —, and every panel
every :data:`AGE_REFRESH_S` so that ages and "stale" notes move. Nothing polls while nothing changes. Keys and
command lines go to the :class:`~dmp_recognition.console.commands.Dispatcher`, which returns at once. It works in
any terminal (SSH, tmux, no display).
"""

from __future__ import annotations

import threading
import time

from rich.console import Console
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.message import Message
from textual.timer import Timer
from textual.widgets import Footer, Input, RichLog, Static

from dmp_recognition.console import render
from dmp_recognition.console.commands import Dispatcher

AGE_REFRESH_S = 1.0  # every panel is redrawn at least this often (ages, stale notes), s
BAR_MARGIN = 22  # columns of the recognition panel not used by the bars (label, value, border)
MIN_BAR_WIDTH = 10
TWO_JOINT_COLUMNS_WIDTH = 60  # robot panel width from which joints are listed in two columns


def _plain(renderable) -> str:
    """Text of a rich Text or Group of Texts (to tell whether a part changed)."""
    items = getattr(renderable, "renderables", None)
    if items is None:
        return getattr(renderable, "plain", str(renderable))
    return "\n".join(_plain(r) for r in items)


class StateChanged(Message):
    """A panel of the console state changed (posted from any thread)."""


class Panel(Static):
    """A bordered panel whose content is a rich renderable."""

    DEFAULT_CSS = """
    Panel { border: round $primary; padding: 0 1; height: 100%; overflow-y: auto; }
    """

    def __init__(self, title: str, **kw) -> None:
        super().__init__("", **kw)
        self.border_title = title


class PanelBox(Vertical):
    """A bordered panel made of parts redrawn at different rates."""

    DEFAULT_CSS = """
    PanelBox { border: round $primary; padding: 0 1; height: 100%; overflow-y: auto; }
    PanelBox > Static { height: auto; }
    #rec_live { text-wrap: nowrap; text-overflow: ellipsis; }
    """

    def __init__(self, title: str, *children, **kw) -> None:
        super().__init__(*children, **kw)
        self.border_title = title


class ConsoleApp(App):
    """Operator console (see the module docstring).

    Parameters
    ----------
    client : StackClient
    state : ConsoleState
    dispatcher : Dispatcher
    refresh_rate : float, optional (default: 30)
        Hz: the recognition panel (bars) and the event log.
    max_joints : int, optional (default: 24)
    panel_rate : float, optional (default: 10)
        Hz: the other panels (mocap, robot, status, workflow).
    """

    TITLE = "dmp_recognition operator console"
    AUTO_FOCUS = None  # keys act at once; ':' focuses the command line
    CSS = """
    #status { height: 1; padding: 0 1; background: $panel; }
    #panels { height: 1fr; min-height: 16; }
    #mocap { width: 1fr; }
    #recognition { width: 2fr; }
    #robot { width: 1fr; }
    #workflow { height: 5; }
    #log { height: 1fr; min-height: 5; border: round $secondary; }
    #command { height: 3; }
    """
    BINDINGS = [
        Binding("ctrl+e", "command('estop')", "E-STOP", priority=True),
        Binding("e", "command('estop')", "e-stop", show=False),
        Binding("a", "command('arm')", "arm"),
        Binding("d", "command('disarm')", "disarm"),
        Binding("r", "command('reset')", "reset e-stop"),
        Binding("x", "command('episode')", "reset episode"),
        Binding("u", "prefill('upsilon ')", "Upsilon"),
        Binding("l", "prefill('load ')", "load model"),
        Binding("b", "cycle('behaviour')", "behaviour"),
        Binding("o", "cycle('object')", "object"),
        Binding("n", "command('record')", "record"),
        Binding("t", "prefill('train')", "train"),
        Binding("c", "command('cancel')", "cancel"),
        Binding("colon", "prefill('')", "command line"),
        Binding("question_mark", "command('help')", "help"),
        Binding("q", "command('quit')", "quit"),
        Binding("ctrl+q", "command('quit')", "quit", show=False, priority=True),
        Binding("escape", "unfocus", "leave command line", show=False),
    ]

    def __init__(
        self,
        client,
        state,
        dispatcher: Dispatcher,
        refresh_rate: float = 30.0,
        max_joints: int = 24,
        panel_rate: float = 10.0,
    ) -> None:
        super().__init__()
        self.client, self.state, self.dispatcher = client, state, dispatcher
        dispatcher.on_quit = self.exit
        dispatcher.on_clear = self._clear_log
        self.refresh_period = 1.0 / float(refresh_rate)
        self.panel_period = 1.0 / float(panel_rate)
        self._last_slow = 0.0
        self.max_joints = int(max_joints)
        self._shown: dict = {}
        self._last_full = 0.0
        self._last_redraw = 0.0
        self._log_seq = 0
        self.shown_bars: list = []  # (label, signal) of the last drawn bars (tests read it)
        self._part_cache: dict = {}  # per part: its height (lines) or its last text
        self.redraws = 0
        self._notified = threading.Event()  # a StateChanged message is pending
        self._timer: Timer | None = None  # a deferred redraw is scheduled

    def compose(self) -> ComposeResult:
        """Status line, three panels, workflow panel, event log, command line, key footer."""
        yield Static(id="status")
        with Horizontal(id="panels"):
            yield Panel("Mocap input", id="mocap")
            yield PanelBox(
                "Recognition", Static(id="rec_info"), Static(id="rec_live"), Static(id="rec_decision"), id="recognition"
            )
            yield Panel("Robot", id="robot")
        yield Panel("Recording / training", id="workflow")
        log = RichLog(id="log", max_lines=self.state._log.maxlen, wrap=True)
        log.border_title = "Events"
        yield log
        yield Input(
            placeholder="command (':' to type, 'help' for the list, Esc to leave)", id="command", select_on_focus=False
        )
        yield Footer()

    def on_mount(self) -> None:
        """Connect the client (non-blocking) and start the refresh timer."""
        self.client.start(self.state)
        self.state.log("info", "console", f"operator console started: {self.client.describe()}; press ? for help")
        self.state.add_listener(self._state_touched)
        self.set_interval(AGE_REFRESH_S, self.refresh_panels)
        self.refresh_panels()

    def _state_touched(self) -> None:
        """State listener (any thread): post one :class:`StateChanged` at a time."""
        if not self._notified.is_set():
            self._notified.set()
            self.post_message(StateChanged())

    def on_state_changed(self, _message: StateChanged) -> None:
        """Redraw now, or when the refresh rate allows it."""
        self._notified.clear()
        self._redraw_soon(self._last_redraw + self.refresh_period - time.monotonic())

    def _redraw_soon(self, delay: float) -> None:
        if delay <= 0:
            self.refresh_panels()
        elif self._timer is None:
            self._timer = self.set_timer(delay, self._deferred)

    def _deferred(self) -> None:
        self._timer = None
        self.refresh_panels()

    def on_unmount(self) -> None:
        """Cancel background jobs and disconnect."""
        self.dispatcher.shutdown()
        self.client.stop()

    # ------------------------------------------------------------------ drawing
    def _bar_width(self) -> int:
        w = self.query_one("#recognition").size.width
        return max(MIN_BAR_WIDTH, w - BAR_MARGIN) if w else render.BAR_WIDTH

    def refresh_panels(self) -> None:
        """Redraw the panels whose data changed (all of them every AGE_REFRESH_S) and append new log lines."""
        try:
            self._refresh_panels()
        except NoMatches:  # the app is closing: its widgets are gone
            return

    def _refresh_panels(self) -> None:
        now = time.monotonic()
        full = now - self._last_full >= AGE_REFRESH_S - 0.05  # the age timer may fire a little early
        versions = self.state.versions
        if not full and all(self._shown.get(k) == v for k, v in versions.items()):
            return
        snap = self.state.snapshot()
        v = snap.versions
        if full:
            self._last_full = now
        slow_due = full or now - self._last_slow >= self.panel_period
        if slow_due:
            self._last_slow = now

        def changed(*keys, slow: bool = True) -> bool:
            due = full or any(self._shown.get(k) != v[k] for k in keys)
            if due and slow and not slow_due:
                keep.update(keys)  # drawn at the next slow tick; remember that it changed
                return False
            return due

        keep: set = set()
        # layout=False: the panels are sized by the layout, not by their content (a re-layout per update is
        # what costs most CPU in textual)
        if changed("link"):
            self.query_one("#status", Static).update(
                render.render_status(snap.link, self.client.describe()), layout=False
            )
        if changed("link", "mocap"):
            self.query_one("#mocap", Panel).update(render.render_mocap(snap), layout=False)
        if changed("recognition", slow=False):  # the bars follow the input rate
            r = snap.recognition
            self._put(
                "#rec_live",
                render.render_recognition_live(snap, self._bar_width()),
                lines=1 + (len(r.bars) + (not r.bars_live) if r.bars else 1),
            )
            self.shown_bars = [(f"{b.behaviour}/{b.object}", b.signal) for b in snap.recognition.bars]
        if changed("link", "recognition"):
            self._put("#rec_info", render.render_recognition_info(snap))
            self._put("#rec_decision", render.render_recognition_decision(snap))
        if changed("link", "robot"):
            columns = 2 if self.query_one("#robot").size.width >= TWO_JOINT_COLUMNS_WIDTH else 1
            self.query_one("#robot", Panel).update(render.render_robot(snap, self.max_joints, columns), layout=False)
        if changed("recording", "training", "selection"):
            self.query_one("#workflow", Panel).update(render.render_workflow(snap, self._bar_width()), layout=False)
        if changed("log", slow=False):
            log = self.query_one("#log", RichLog)
            for e in self.state.entries_since(self._log_seq):
                log.write(render.render_log_entry(e))
                self._log_seq = e.seq
        self._shown = {k: (self._shown.get(k) if k in keep else val) for k, val in v.items()}
        self.redraws += 1
        self._last_redraw = now
        if keep:  # slow panels that changed too soon: drawn when the panel rate allows
            self._redraw_soon(self._last_slow + self.panel_period - now)

    def _put(self, selector: str, renderable, lines: int | None = None) -> None:
        """Update a part of a PanelBox. With ``lines`` (unwrapped content of that many lines) the part gets that
        height and is redrawn without a re-layout; otherwise it is redrawn (with a re-layout, its height following
        the wrapped text) only when its text changed."""
        w = self.query_one(selector, Static)
        if lines is not None:
            if lines != self._part_cache.get(selector):
                self._part_cache[selector] = lines
                w.styles.height = lines
            w.update(renderable, layout=False)
            return
        text = _plain(renderable)
        if text != self._part_cache.get(selector):
            self._part_cache[selector] = text
            w.update(renderable)

    def panel_text(self, panel_id: str, width: int | None = None) -> str:
        """Plain text of a panel as drawn now (tests, debugging)."""
        w = self.query_one(f"#{panel_id}")
        if isinstance(w, PanelBox):
            parts = [c for c in w.children if isinstance(c, Static)]
        else:
            parts = [self.query_one(f"#{panel_id}", Static)]
        console = Console(width=width or max(w.size.width, 40), color_system=None, force_terminal=False)
        with console.capture() as cap:
            for part in parts:
                console.print(part.content)
        return cap.get()

    def _clear_log(self) -> None:
        self.query_one("#log", RichLog).clear()

    # ------------------------------------------------------------------ actions
    def action_command(self, line: str) -> None:
        """Run a command line (keys)."""
        self.dispatcher.execute(line)
        self.refresh_panels()

    def action_prefill(self, text: str) -> None:
        """Focus the command line with ``text`` typed."""
        box = self.query_one("#command", Input)
        box.value = text
        box.focus()
        box.cursor_position = len(text)

    def action_cycle(self, which: str) -> None:
        """Next behaviour / object label for the recording."""
        value = self.state.cycle_selection(which)
        self.state.log("info", "console", f"next recording: {which} {value}")

    def action_unfocus(self) -> None:
        """Leave the command line (keys act again)."""
        self.set_focus(None)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Run the typed command; the keys act again afterwards."""
        text = event.value
        event.input.value = ""
        self.set_focus(None)
        if text.strip():
            self.state.log("info", "console", f"> {text.strip()}")
            self.dispatcher.execute(text)
        self.refresh_panels()
