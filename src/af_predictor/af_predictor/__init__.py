"""Data sets from recorded bags, the predictive network ensemble, training, evaluation, the predictor node and bag replay."""
