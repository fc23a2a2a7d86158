//! Many worlds stepped together (rayon). Owned by the PettingZoo/VectorEnv work (issue 3).
