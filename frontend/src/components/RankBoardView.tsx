/**
 * The drag-to-rank widget shared by the ranking screen (candidates) and the
 * block-ranking screen (trials): a pool of boxes and a row of slots,
 * least preferred on the left, most preferred on the right (the paper's
 * layout), numbered with the export's ranks (1 = most preferred).
 *
 * Every move can be made three ways: drag and drop (mouse, touch), the rank
 * buttons on each box (tap-to-place: one tap or Enter, so a phone never
 * needs to drag to a slot off screen), and shortcut keys on the focused box
 * (1..k put it at that rank, 0 / Delete take out, arrow keys shift left or
 * right, F favorite). A box put into the ranking from the pool hands focus
 * to the next unranked box (or, once all are placed, to the caller, e.g.
 * Submit), so ranking by keyboard needs no Tab presses between boxes; a move
 * within the ranking keeps focus on the moved box.
 */
import type { KeyboardEvent, ReactNode } from "react";
import { useEffect, useRef, useState } from "react";
import {
  type BoardState,
  filledCount,
  nudge,
  place,
  pool,
  nextUnranked,
  rankOfSlot,
  slotLabel,
  slotOf,
  slotOfRank,
  unplace,
} from "../lib/rankBoard";
import { DropZone, NO_DRAG, useDragBox } from "./dnd";

export interface BoardItem {
  id: string;
  /** Short name read out and shown on the box ("Candidate A", "Trial 2"). */
  label: string;
  /** Extra lines inside the box (clip status, synthetic item id). */
  detail?: ReactNode;
  /** False while the box may not be ranked yet (its clip is still loading). */
  rankable: boolean;
  /** Why it may not be ranked, read out when the participant tries. */
  blockedReason?: string;
  /** Shown in the box's corner (the favorite star). */
  badge?: ReactNode;
  /** Controls below the box (e.g. retry a failed clip); clicks there never play or drag. */
  footer?: ReactNode;
  /** Extra data-* attributes on the box (e.g. data-trajectory-id). */
  data?: Record<string, string | number>;
}

export interface BoardTestIds {
  item: string;
  slot: string;
  /** The attribute carrying the item's id on its box. */
  itemIdAttr: string;
}

export const POOL_ZONE = "pool";
export const slotZone = (slot: number): string => `slot:${slot}`;
export function slotOfZone(zone: string): number | null {
  const m = /^slot:(\d+)$/.exec(zone);
  return m ? Number(m[1]) : null;
}

export interface RankBoardViewProps {
  board: BoardState;
  items: ReadonlyMap<string, BoardItem>;
  testIds: BoardTestIds;
  /** A new arrangement and a sentence describing it for the live region. */
  onChange: (board: BoardState, announcement: string) => void;
  onBlocked: (message: string) => void;
  /** Enter or click on a box: play its clip. */
  onActivate?: (itemId: string) => void;
  /** F or the star button: make it the favorite. */
  onFavorite?: (itemId: string) => void;
  poolTitle: string;
  helpId: string;
  disabled?: boolean;
  /**
   * Every box is placed after a move from the pool: move focus on (e.g. to
   * Submit); false when it could not (then focus stays on the moved box).
   */
  onFilled?: () => boolean;
}

/** Apply a drop from the drag system; returns null when nothing changes. */
export function applyDrop(
  board: BoardState,
  itemId: string,
  zone: string,
  items: ReadonlyMap<string, BoardItem>,
): { board: BoardState; announcement: string } | null {
  const item = items.get(itemId);
  if (!item) return null;
  if (zone === POOL_ZONE) {
    if (slotOf(board, itemId) < 0) return null;
    return {
      board: unplace(board, itemId),
      announcement: `${item.label} taken out of the ranking.`,
    };
  }
  const slot = slotOfZone(zone);
  if (slot === null || slot >= board.slots.length) return null;
  if (slotOf(board, itemId) === slot) return null;
  return {
    board: place(board, itemId, slot),
    announcement: describePlacement(board, itemId, slot, items),
  };
}

function describePlacement(
  before: BoardState,
  itemId: string,
  slot: number,
  items: ReadonlyMap<string, BoardItem>,
): string {
  const label = items.get(itemId)?.label ?? itemId;
  const occupant = before.slots[slot];
  const from = slotOf(before, itemId);
  let text = `${label} placed in ${slotLabel(slot, before.slots.length).toLowerCase()}.`;
  if (occupant && occupant !== itemId) {
    const other = items.get(occupant)?.label ?? occupant;
    text +=
      from >= 0
        ? ` ${other} moved to ${slotLabel(from, before.slots.length).toLowerCase()}.`
        : ` ${other} went back to the unranked boxes.`;
  }
  const after = place(before, itemId, slot);
  const filled = filledCount(after);
  text +=
    filled === after.slots.length
      ? " All ranks are filled."
      : ` ${filled} of ${after.slots.length} ranks filled.`;
  return text;
}

export function RankBoardView(props: RankBoardViewProps) {
  const { board, items, testIds, poolTitle, helpId } = props;
  const [focusItem, setFocusItem] = useState<string | null>(null);
  const root = useRef<HTMLDivElement>(null);

  // After a keyboard or button move the boxes are re-rendered in their new places, so focus is
  // set again once they are: on the next unranked box, on the caller's target, or the mover.
  const [focusFilled, setFocusFilled] = useState<string | null>(null);
  const onFilled = props.onFilled;
  useEffect(() => {
    if (!root.current) return;
    const focusBox = (id: string): void =>
      root.current
        ?.querySelector<HTMLElement>(`[data-box-main="${CSS.escape(id)}"]`)
        ?.focus({ preventScroll: false });
    if (focusFilled) {
      if (!onFilled?.()) focusBox(focusFilled);
      setFocusFilled(null);
    } else if (focusItem) {
      focusBox(focusItem);
      setFocusItem(null);
    }
  }, [focusItem, focusFilled, board, onFilled]);

  const change = (next: BoardState, announcement: string, moved: string): void => {
    props.onChange(next, announcement);
    const target = nextUnranked(board, next, moved);
    if (target === null) setFocusFilled(moved);
    else setFocusItem(target);
  };

  const guard = (itemId: string): boolean => {
    const item = items.get(itemId);
    if (!item) return false;
    if (props.disabled) return false;
    if (!item.rankable) {
      props.onBlocked(item.blockedReason ?? `${item.label} cannot be ranked yet.`);
      return false;
    }
    return true;
  };

  const placeAt = (itemId: string, slot: number): void => {
    if (!guard(itemId) || slotOf(board, itemId) === slot) return;
    change(place(board, itemId, slot), describePlacement(board, itemId, slot, items), itemId);
  };

  const takeOut = (itemId: string): void => {
    if (!guard(itemId) || slotOf(board, itemId) < 0) return;
    const label = items.get(itemId)?.label ?? itemId;
    change(unplace(board, itemId), `${label} taken out of the ranking.`, itemId);
  };

  const shift = (itemId: string, direction: -1 | 1): void => {
    if (!guard(itemId)) return;
    const next = nudge(board, itemId, direction);
    if (next === board) return;
    const to = slotOf(next, itemId);
    change(next, describePlacement(board, itemId, to, items), itemId);
  };

  const onKey = (itemId: string, event: KeyboardEvent): void => {
    if (event.altKey || event.ctrlKey || event.metaKey) return;
    const n = board.slots.length;
    if (/^[1-9]$/.test(event.key) && Number(event.key) <= n) {
      event.preventDefault();
      placeAt(itemId, slotOfRank(Number(event.key), n));
    } else if (event.key === "0" || event.key === "Delete" || event.key === "Backspace") {
      event.preventDefault();
      takeOut(itemId);
    } else if (event.key === "ArrowLeft" || event.key === "ArrowRight") {
      event.preventDefault();
      shift(itemId, event.key === "ArrowLeft" ? -1 : 1);
    } else if ((event.key === "f" || event.key === "F") && props.onFavorite) {
      event.preventDefault();
      props.onFavorite(itemId);
    }
  };

  const renderBox = (itemId: string) => {
    const item = items.get(itemId);
    if (!item) return null;
    return (
      <RankBox
        key={itemId}
        item={item}
        board={board}
        testIds={testIds}
        helpId={helpId}
        disabled={props.disabled ?? false}
        onKey={(e) => onKey(itemId, e)}
        onActivate={props.onActivate ? () => props.onActivate?.(itemId) : undefined}
        onFavorite={props.onFavorite ? () => props.onFavorite?.(itemId) : undefined}
        onPlace={(slot) => placeAt(itemId, slot)}
        onTakeOut={() => takeOut(itemId)}
      />
    );
  };

  const unranked = pool(board);
  const n = board.slots.length;
  return (
    <div className="rank-board" ref={root}>
      <section className="pool-section" aria-labelledby={`${helpId}-pool`}>
        <h3 id={`${helpId}-pool`} className="board-heading">
          {poolTitle}
        </h3>
        <DropZone id={POOL_ZONE} className="pool" label={poolTitle}>
          {unranked.length === 0 ? (
            <p className="pool-empty">All boxes are placed. Drag one back here to take it out.</p>
          ) : (
            unranked.map(renderBox)
          )}
        </DropZone>
      </section>
      <section className="ranking-section" aria-labelledby={`${helpId}-ranking`}>
        <h3 id={`${helpId}-ranking`} className="board-heading">
          Your ranking
        </h3>
        <div className="rank-scale" aria-hidden="true">
          <span>← least preferred</span>
          <span>most preferred →</span>
        </div>
        <ol
          className="slots"
          aria-label={`Ranks, ${n} (least preferred) on the left to 1 (most preferred) on the right`}
        >
          {board.slots.map((occupant, slot) => (
            <li key={slot} className="slot-cell">
              <DropZone
                id={`slot:${slot}`}
                className={`slot${occupant ? " filled" : ""}`}
                testId={testIds.slot}
                extra={{ "data-rank": rankOfSlot(slot, n) }}
                label={slotLabel(slot, n)}
              >
                <span className="slot-label">{slotLabel(slot, n)}</span>
                {occupant ? (
                  renderBox(occupant)
                ) : (
                  <span className="slot-empty">Drop a box here</span>
                )}
              </DropZone>
            </li>
          ))}
        </ol>
      </section>
    </div>
  );
}

interface RankBoxProps {
  item: BoardItem;
  board: BoardState;
  testIds: BoardTestIds;
  helpId: string;
  disabled: boolean;
  onKey: (e: KeyboardEvent) => void;
  onActivate: (() => void) | undefined;
  onFavorite: (() => void) | undefined;
  onPlace: (slot: number) => void;
  onTakeOut: () => void;
}

function RankBox({ item, board, testIds, helpId, disabled, ...handlers }: RankBoxProps) {
  const drag = useDragBox(item.id, disabled || !item.rankable);
  const current = slotOf(board, item.id);
  const n = board.slots.length;
  return (
    <div
      ref={drag.ref}
      {...drag.listeners}
      data-drag-id={drag.dragId}
      className={`box${drag.isDragging ? " is-dragging" : ""}${item.rankable ? "" : " is-blocked"}`}
      data-testid={testIds.item}
      {...{ [testIds.itemIdAttr]: item.id }}
      data-rankable={item.rankable ? "true" : "false"}
      {...item.data}
      data-rank={current >= 0 ? rankOfSlot(current, n) : undefined}
      onClick={(e) => {
        // Clicks on the small buttons are theirs; a click anywhere else plays the clip.
        if (e.target instanceof Element && e.target.closest(`[${NO_DRAG}]`)) return;
        handlers.onActivate?.();
      }}
    >
      <button
        type="button"
        className="box-main"
        data-box-main={item.id}
        aria-label={`${item.label}${current >= 0 ? `, in ${slotLabel(current, n).toLowerCase()}` : ", not ranked"}${handlers.onActivate ? ". Press Enter to play" : ""}`}
        aria-describedby={helpId}
        aria-keyshortcuts={`${Array.from({ length: n }, (_, i) => i + 1).join(" ")} 0 Delete ArrowLeft ArrowRight${handlers.onFavorite ? " F" : ""}`}
        onKeyDown={handlers.onKey}
      >
        <span className="box-label">{item.label}</span>
        {item.badge}
        {item.detail}
      </button>
      <div
        className="box-tools"
        {...{ [NO_DRAG]: "" }}
        role="group"
        aria-label={`Rank ${item.label}`}
      >
        {board.slots.map((_, slot) => (
          <button
            key={slot}
            type="button"
            className="pos-button"
            aria-pressed={current === slot}
            aria-label={`Put ${item.label} in ${slotLabel(slot, n).toLowerCase()}`}
            title={slotLabel(slot, n)}
            disabled={disabled || !item.rankable}
            onClick={() => handlers.onPlace(slot)}
          >
            {rankOfSlot(slot, n)}
          </button>
        ))}
        {current >= 0 && (
          <button
            type="button"
            className="pos-button out"
            aria-label={`Take ${item.label} out of the ranking`}
            title="Take out"
            disabled={disabled}
            onClick={handlers.onTakeOut}
          >
            ×
          </button>
        )}
        {handlers.onFavorite && (
          <button
            type="button"
            className="fav-button"
            aria-label={`Make ${item.label} your favorite`}
            title="Make favorite"
            data-testid="make-favorite"
            onClick={handlers.onFavorite}
          >
            ☆
          </button>
        )}
      </div>
      {item.footer && (
        <div className="box-footer" {...{ [NO_DRAG]: "" }}>
          {item.footer}
        </div>
      )}
    </div>
  );
}
