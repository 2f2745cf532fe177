"""The arm laws, the schemes' controllers and policies, the estimators, and the set-up of a run."""
