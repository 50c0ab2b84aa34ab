"""Operator console: a terminal UI (textual) for the person running the experiment.

Layers (data flows one way; each is testable alone):

- :mod:`.config` -- ``config/console.yaml`` validated;
- :mod:`.state` -- pure state model of the panels, updated from (duck-typed) ROS messages;
- :mod:`.client` -- the stack interface (non-blocking commands with timeouts); :mod:`.ros_client` over rospy,
  :mod:`.health` (master / node pings by XML-RPC), :mod:`.fake` in memory;
- :mod:`.recording` -- next motion on the VZ4000 LCM stream -> one trial appended to a trial folder;
- :mod:`.training` -- retraining the behaviour library in a child process with progress;
- :mod:`.commands` -- command line parsing and dispatch (keys map to commands);
- :mod:`.render` -- rich renderables of the panels; :mod:`.app` -- the textual app; :mod:`.main` -- CLI.
"""
