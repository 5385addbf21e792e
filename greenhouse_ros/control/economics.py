"""The prices of the economic performance index (SPEC §6, after Morcego et al. 2023).

EPI = C_PRI1 + C_PRI2 * y1_final [kg m-2] - h * sum_k (C_HEAT * u3(k) + C_CO2 * 1e-6 * u1(k)),
[Hfl m-2]. The scores compute it; the oracle controller maximises it.
"""

C_PRI1 = 1.8        # Hfl m-2
C_PRI2 = 16.0       # Hfl per kg dry weight
C_HEAT = 6.35e-9    # Hfl J-1
C_CO2 = 0.42        # Hfl per kg CO2
