"""What is kept: MLflow tracking and the on-disk cell records."""
