"""The inter-agent packet network: state broadcasts as MAVLink 2 bytes over lossy, delayed links.

- :mod:`.codec`: :class:`StateSample` <-> GLOBAL_POSITION_INT + ATTITUDE frames.
- :mod:`.channel`: :class:`Network` of directed links with :class:`LinkParams`
  (latency + jitter on whole physics ticks, Bernoulli or Gilbert-Elliott loss, range loss, FIFO or
  reordering, duplicates), one random generator per link.
- :mod:`.receiver`: :class:`NeighbourTable`, the newest sample per (receiver,
  sender) with ages and optional dead reckoning for the formation law.
"""

from testbed.environment.network.channel import DRAWS_PER_PACKET, LinkParams, LinkStats, Network
from testbed.environment.network.codec import DecodeCounters, ExactCodec, StateCodec, StateSample
from testbed.environment.network.receiver import NeighbourSnapshot, NeighbourTable, TableCounters
from testbed.geodesy import ned_from_geodetic  # re-exported: it lived in .codec before

__all__ = [
    "DRAWS_PER_PACKET",
    "DecodeCounters",
    "ExactCodec",
    "LinkParams",
    "LinkStats",
    "NeighbourSnapshot",
    "NeighbourTable",
    "Network",
    "StateCodec",
    "StateSample",
    "TableCounters",
    "ned_from_geodetic",
]
