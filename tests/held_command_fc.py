"""``python -m tests.held_command_fc ARGS --held-after K``: the flight-computer process whose
law's command is held from sample ``K`` on.

A held command is what the law returns for a non-finite input (the plant's values grown past
what the arithmetic holds); decoded bus values are always finite, so a test makes the node's
own law hold to check what the node does with such a command.  A test-support module (not
installed; the rig never imports it).
"""

from __future__ import annotations

import sys
from dataclasses import replace

from bus.runtime.node_base import node_main
from flight_computer.__main__ import _design_argument, _flight_computer_node


class HeldFrom:
    """A law whose command is held (``held=True``) from its step ``after`` on."""

    def __init__(self, law, after: int) -> None:
        self.law, self.after, self.steps = law, after, 0

    def step(self, measurement, setpoint):
        command = self.law.step(measurement, setpoint)
        self.steps += 1
        return replace(command, held=True) if self.steps > self.after else command

    def __getattr__(self, name: str):
        return getattr(self.law, name)


def _arguments(parser) -> None:
    _design_argument(parser)
    parser.add_argument("--held-after", type=int, required=True, metavar="K",
                        help="samples of the law's own commands before they are held")


def _node(args, cfg, scenario, duration_s, stop):
    node = _flight_computer_node(args, cfg, scenario, duration_s, stop)
    node.law = HeldFrom(node.law, args.held_after)
    return node


if __name__ == "__main__":
    sys.exit(node_main("tests.held_command_fc", __doc__, _node, None, _arguments))
