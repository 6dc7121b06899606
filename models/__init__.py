"""dmeda_ctrl.models: symbolic CasADi models (robot, ESO, controllers, closed loop)."""
