"""Looking at runs and policies: training curves, rollout videos and the interactive viewer."""
