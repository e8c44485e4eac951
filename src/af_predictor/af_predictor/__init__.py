"""Data sets from bags, the predictive network ensemble, training, evaluation, predictor node, replay."""
