//! VRPN (placeholder of the lead; the VRPN helper fills this module).
