//! Prestress S₀ by the fixed-point procedure of paper eq. 6–7 (Hsu & Bazilevs 2011).
