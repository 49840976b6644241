//! OptiTrack NatNet (placeholder of the lead; the NatNet helper fills this module).
