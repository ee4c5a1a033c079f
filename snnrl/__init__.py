"""snnrl: a hybrid spiking-actor / deep-critic DDPG agent that reaches, grasps and
carries a box (Oikonomou, Kansizoglou, Gasteratos, Machines 2023, 11, 162)."""

__version__ = "0.1.0"
