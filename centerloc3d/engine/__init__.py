"""Training, evaluation, prediction and export engines."""
