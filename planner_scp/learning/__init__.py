"""Learned warm starts: problem sampler, dataset generation, polynomial targets, MLP, training, evaluation."""
