"""The learner's pure parts: state types, networks, the replay buffer and the one DDPG-family
update (DMDDPG, MADDPG, DDPG). Nothing here knows the env beyond its observation and action
layout, or how a training run is organized."""
