"""Runnable examples of dmeda_ctrl; each module has ``main(out_dir, show=False)``."""
