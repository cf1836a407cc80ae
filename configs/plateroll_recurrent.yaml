# Ablation (recurrent policy): an LSTM (64 units, separate actor and critic LSTMs,
# sb3-contrib's RecurrentPPO) before the 128x128 MLP, so the agent can integrate what sensing
# told it over the episode.  2 M steps (an LSTM update costs about twice an MLP update on
# this machine; the committed run trained 1 M, then was resumed to 2 M).
inherit: plateroll_mixed.yaml
name: plateroll-recurrent
policy:
  recurrent: true  # lstm_hidden_size: 64, PolicyConfig's default
train:
  total_timesteps: 2000000
