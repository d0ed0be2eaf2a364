"""From the leader's path to each drone's path: formation slots, aim, launch, sorties, timing, checks."""
