"""State encoders of case study B: the printing state's 64^3 SDF -> the agent's observation (see :mod:`.encoders`).

Importing this package loads numpy only (the CP encoders need nothing else); torch is imported when a CAE encoder
is made (:mod:`.cae`).
"""

from simulation.state.encoders import (
    ENCODERS,
    SHIPPED_WEIGHTS_DIR,
    CAEEncoder,
    CPEncoder,
    Encoder,
    HeightsEncoder,
    RawEncoder,
    from_wire,
    make_encoder,
    shipped_weights,
)

__all__ = ["ENCODERS", "SHIPPED_WEIGHTS_DIR", "CAEEncoder", "CPEncoder", "Encoder", "HeightsEncoder", "RawEncoder",
           "from_wire", "make_encoder", "shipped_weights"]
