# CSV + wandb + TensorBoard.
defaults:
  - csv
  - wandb
  - tensorboard
