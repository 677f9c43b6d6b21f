"""The paper's 2-aircraft dogfight on JSBSim's F-16 (``pdo/Dogfight-v0``)."""
