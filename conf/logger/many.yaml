# CSV + wandb + TensorBoard (TensorBoard is optional: pip install -e ".[tensorboard]").
defaults:
  - csv
  - wandb
  - tensorboard
