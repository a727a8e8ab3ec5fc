"""One file per task: its configuration, observation layout, rewards and terminations."""
