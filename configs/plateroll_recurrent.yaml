# Ablation (recurrent policy): an LSTM (64 units, separate actor and critic LSTMs,
# sb3-contrib's RecurrentPPO) before the 128x128 MLP, so the agent can integrate what sensing
# told it over the episode.  1 M steps (an LSTM update costs about twice an MLP update on
# this machine): compare with plateroll.yaml's learning curve at the same steps.
inherit: plateroll.yaml
name: plateroll-recurrent
policy:
  recurrent: true
  lstm_hidden_size: 64
train:
  total_timesteps: 1000000
