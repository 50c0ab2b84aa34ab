"""Re-export of :mod:`dmp_recognition.testing.recognizer_testing` (the recognizer's test helpers live there)."""

from dmp_recognition.testing.recognizer_testing import *  # noqa: F401,F403
from dmp_recognition.testing.recognizer_testing import (  # noqa: F401
    LCM_GROUP,
    MARKER_IDS,
    RosMaster,
    StreamFrame,
    frame_message,
    free_port,
    offline_decisions,
    offline_episodes,
    stream_frames,
    unique_lcm_url,
)
