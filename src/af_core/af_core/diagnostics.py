"""A node's input counts, reported periodically on ``/diagnostics`` and in the log whenever they change.

Nodes count what they receive by reason (``windows_published``, ``non_finite``, ...). Counts named in
``information`` describe normal traffic; any other count is an input the node dropped, which turns the
diagnostic status to WARN. The log gets one line per change, not one per period.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from af_core.node import reliable_qos, steady_timer
from af_core.topics import DIAGNOSTICS


class CountReport:
    """Publishes ``counts`` of ``node`` every ``period`` seconds as one DiagnosticStatus named ``name``."""

    def __init__(
        self,
        node: Any,
        counts: Counter,
        *,
        name: str,
        what: str,
        information: frozenset[str],
        period: float,
        detail: Callable[[], str] | None = None,
    ):
        self.node, self.counts, self.name, self.what, self.information = node, counts, name, what, information
        self.detail = detail
        self._logged: Counter = Counter()
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS, reliable_qos(10))
        steady_timer(node, period, self.report)  # reports while the sim (and its clock) pauses, too

    def dropped(self) -> dict[str, int]:
        return {key: value for key, value in self.counts.items() if key not in self.information}

    def report(self) -> None:
        dropped = self.dropped()
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if dropped else DiagnosticStatus.OK,
            name=f"{self.name}: {self.what}",
            message=f"{sum(dropped.values())} {self.what} dropped or unusable" if dropped else f"all {self.what} used",
            hardware_id=self.name,
            values=[KeyValue(key=key, value=str(value)) for key, value in sorted(self.counts.items())],
        )
        diagnostics = DiagnosticArray(status=[status])
        diagnostics.header.stamp = self.node.get_clock().now().to_msg()  # the sim time with use_sim_time
        self._publisher.publish(diagnostics)
        if self.counts != self._logged:
            self._logged = Counter(self.counts)
            line = "counts: " + ", ".join(f"{key}={value}" for key, value in sorted(self.counts.items()))
            self.node.get_logger().info(line + (f"; {self.detail()}" if self.detail else ""))
