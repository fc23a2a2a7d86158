//! The paper's robust decentralized NMPC (issue "DNMPC"). Owned by src/mpc/.
