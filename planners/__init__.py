"""dmeda_ctrl.planners: grid maps, A*, MMAS, DE-MMACO, baselines, trajectories, continuous optimisers."""
