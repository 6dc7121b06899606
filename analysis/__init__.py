"""dmeda_ctrl.analysis: linearisation, stability, loops, observer gain study, reports, benchmarks."""
