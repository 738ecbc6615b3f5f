"""The benchmark's baseline controllers (the paper's Sec. 4.2): greedy analytic pushes, Imp-Plan,
Imp-Inv, Flow; the benchmark registry (`ocmpc_evaluation.methods`) builds them."""
