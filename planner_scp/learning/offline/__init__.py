"""The offline learning pipeline: sample and solve problems, train the models, evaluate them."""
