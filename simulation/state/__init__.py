"""State encoders of case study B: the printing state's 64^3 SDF -> the agent's observation (see :mod:`.encoders`).

Importing this package loads numpy only: tensorly is imported when a CP encoder is made, torch when a CAE one is
(:mod:`.cae`).
"""

from simulation.state.encoders import (
    ENCODERS,
    CAEEncoder,
    CPEncoder,
    Encoder,
    RawEncoder,
    from_wire,
    make_encoder,
)

__all__ = ["ENCODERS", "CAEEncoder", "CPEncoder", "Encoder", "RawEncoder", "from_wire", "make_encoder"]
