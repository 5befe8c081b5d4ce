"""geocage: plan how a fleet of AUVs cages and captures an underwater entity.

The pipeline follows Özkahraman & Ögren, "Underwater Caging and Capture for
Autonomous Underwater Vehicles": terrain -> contaminated set -> containing
cage (min cut) -> sensor stations (set cover) -> bottleneck assignment ->
capturing sphere (Thomson points) -> shrink to capture.
"""

from __future__ import annotations

__version__ = "0.1.0"
