"""ocmpc_sim_bridge: the stand-in world (MuJoCo cell, bridge node, demo, benchmarks)."""
