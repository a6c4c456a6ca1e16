import json
import shutil

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from gcrsl.datasets import METADATA_KEY, DatasetError, load_dataset, read_metadata


@pytest.fixture
def good(small_datasets, tmp_path):
    path = tmp_path / "good.parquet"
    shutil.copy(small_datasets["pointmaze-umaze"], path)
    return path


def test_metadata_records_name_version_parameters_seed(good):
    meta = read_metadata(good)
    assert meta["dataset"] == "pointmaze-umaze"
    assert meta["seed"] == 0
    assert meta["generator_version"] >= 1
    assert meta["parameters"]["transitions_requested"] == 20_000
    assert meta["parameters"]["controller"]["action_noise"] == 0.5


def test_truncated_file_is_reported(good):
    data = good.read_bytes()
    good.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="not a readable Parquet file"):
        load_dataset(good)


def test_missing_file_is_reported(tmp_path):
    with pytest.raises(DatasetError, match="no such file"):
        load_dataset(tmp_path / "absent.parquet")


def test_missing_column_is_reported(good):
    table = pq.read_table(good).drop_columns(["action"])
    pq.write_table(table, good)
    with pytest.raises(DatasetError, match="missing column 'action'"):
        load_dataset(good)


def test_wrong_type_is_reported(good):
    table = pq.read_table(good)
    i = table.schema.get_field_index("terminal")
    table = table.set_column(
        i, "terminal", pa.array(table.column("terminal").to_numpy().astype("int8"))
    )
    pq.write_table(table, good)
    with pytest.raises(DatasetError, match="column 'terminal' has type int8, expected bool"):
        load_dataset(good)


def test_foreign_parquet_is_reported(tmp_path):
    path = tmp_path / "other.parquet"
    pq.write_table(pa.table({"x": [1, 2, 3]}), path)
    # the metadata names the dataset, and so the widths its columns must have: it comes first
    with pytest.raises(DatasetError, match="no gcrsl metadata; not written by gcrsl"):
        load_dataset(path)


def test_row_count_mismatch_is_reported(good):
    table = pq.read_table(good)
    pq.write_table(table.slice(0, table.num_rows - 1), good)  # keeps the schema metadata
    with pytest.raises(DatasetError, match="metadata says"):
        load_dataset(good)


def test_broken_episode_structure_is_reported(good):
    table = pq.read_table(good)
    meta = json.loads(table.schema.metadata[METADATA_KEY])
    sliced = table.slice(5, table.num_rows - 5)  # starts mid-episode
    meta["transitions"] = sliced.num_rows
    sliced = sliced.replace_schema_metadata({METADATA_KEY: json.dumps(meta).encode()})
    pq.write_table(sliced, good)
    with pytest.raises(DatasetError, match="first row has step"):
        load_dataset(good)
