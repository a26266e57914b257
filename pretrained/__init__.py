"""Shipped model folders (weights, config, card); see posefix.hub."""
