# A constant goal tolerance (no curriculum): `adr=fixed adr.tolerance_start_m=0.1`.
enabled: false
tolerance_start_m: 0.5
tolerance_end_m: 0.05
steps: 25
shrink_at: 0.63
grow_at: 0.10
window: 5
update_every: 1            # PPO iterations between decisions (16 at 2,048-frame batches = the reference's cadence)
retreat: once
after: null                # a curriculum term (conf/curriculum) the ADR waits for: it acts once that term is done
