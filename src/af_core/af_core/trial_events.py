"""The kinds of ``af_msgs/TrialEvent`` (the message's ``START`` and ``END``) for code that reads trial events
without the message package: records decoded from bags, test doubles. A test keeps them equal to the message's."""

from __future__ import annotations

START = 0
"""Before a trial's first tick: the trial's spec."""
END = 1
"""After the object settled: the trial's ground truth (final pose, effect, grasped)."""
