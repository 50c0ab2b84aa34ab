"""Console state of the recording / training panel and of the label of the next recording (a part of
:class:`~dmp_recognition.console.state.ConsoleState`)."""

from __future__ import annotations

from dmp_recognition.console.views import PanelState


class WorkflowPanel(PanelState):
    """Recording / training panel and the label selection (part of :class:`ConsoleState`: its lock, clocks,
    counters and views are set up there)."""

    # ------------------------------------------------------------------ recording / training / selection
    def update_recording(self, **fields) -> None:
        """Set fields of :class:`RecordingView`."""
        with self._lock:
            for k, v in fields.items():
                if not hasattr(self.recording, k):
                    raise AttributeError(f"RecordingView has no field {k!r}")
                setattr(self.recording, k, v)
            self._touch("recording")

    def update_training(self, **fields) -> None:
        """Set fields of :class:`TrainingView`."""
        with self._lock:
            for k, v in fields.items():
                if not hasattr(self.training, k):
                    raise AttributeError(f"TrainingView has no field {k!r}")
                setattr(self.training, k, v)
            self._touch("training")

    def set_choices(self, behaviours: list, objects: list) -> None:
        """Label choices from the configuration (merged with the model's behaviours)."""
        with self._lock:
            self._extra_behaviours = list(behaviours)
            self.selection.objects = list(objects)
            self._refresh_choices()
            if not self.selection.object and objects:
                self.selection.object = objects[0]
            self._touch("selection")

    def _refresh_choices(self) -> None:
        merged = list(self._model_behaviours)
        merged += [b for b in self._extra_behaviours if b not in merged]
        self.selection.behaviours = merged
        if not self.selection.behaviour and merged:
            self.selection.behaviour = merged[0]
        self._touch("selection")

    def select(self, behaviour: str | None = None, obj: str | None = None) -> None:
        """Choose the label of the next recording (any name; the choices are suggestions)."""
        with self._lock:
            if behaviour is not None:
                self.selection.behaviour = behaviour
            if obj is not None:
                self.selection.object = obj
            self._touch("selection")

    def cycle_selection(self, which: str) -> str:
        """Next behaviour (``which="behaviour"``) or object among the choices; returns the new value."""
        with self._lock:
            s = self.selection
            choices, cur = (s.behaviours, s.behaviour) if which == "behaviour" else (s.objects, s.object)
            if not choices:
                return cur
            nxt = choices[(choices.index(cur) + 1) % len(choices)] if cur in choices else choices[0]
            self.select(**({"behaviour": nxt} if which == "behaviour" else {"obj": nxt}))
            return nxt
