"""Learning a push model from few labels: the models, their NTK uncertainty, batch acquisition,
the active-learning rounds, and the labels a learner accepts."""
