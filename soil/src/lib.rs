//! The soil: DiMaio impedance soil model on the bucket (Eq. 6.2–6.10), trench profile, bucket fill, pile, buried objects (thesis §6.2–6.3).
