from drivers.can.e2e import COUNTER_MODULO, crc8_j1850, frame_crc, next_counter
from tests.crc_reference import crc8_sae_j1850 as crc8_bitwise


def test_catalogue_check_value():
    # CRC catalogue: CRC-8/SAE-J1850, check = 0x4B for b"123456789"
    assert crc8_j1850(b"123456789") == 0x4B


def test_table_matches_bitwise_on_many_inputs():
    import random
    rng = random.Random(7)
    for n in range(200):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 16)))
        assert crc8_j1850(data) == crc8_bitwise(data)


def test_id_is_folded_in():
    payload = bytes(range(7))
    a = frame_crc(0x0CFF1090, payload)
    b = frame_crc(0x0CFF1191, payload)
    assert a != b
    assert a == crc8_bitwise(payload + (0x0CFF1090).to_bytes(4, "little"))


def test_counter_wraps_at_15():
    seq = [0]
    for _ in range(20):
        seq.append(next_counter(seq[-1]))
    assert max(seq) == COUNTER_MODULO - 1 == 14
    assert seq[15] == 0


def test_tail_table_is_the_crc_of_the_id_bytes_after_the_data():
    """crc8_tail_table folds the id's four bytes and the xorout into one lookup: checked
    against the bitwise reference over random payloads and ids."""
    import random
    from drivers.can.e2e import TABLE8, crc8_tail_table
    rng = random.Random(11)
    for _ in range(50):
        fid = rng.randrange(1 << 29)
        tail = crc8_tail_table(fid)
        payload = bytes(rng.randrange(256) for _ in range(7))
        reg = 0xFF
        for b in payload:
            reg = TABLE8[reg ^ b]
        assert tail[reg] == crc8_bitwise(payload + fid.to_bytes(4, "little"))
