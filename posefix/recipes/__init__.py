"""The recipes that make the shipped models (``posefix train --recipe NAME``; posefix.train.recipe)."""
